"""Controller gains from configs/controllers/*.yaml, strictly validated.

One flat YAML mapping per law family; unknown keys, wrong types, negative gains and a boundary
layer too thin for the sampling period are ConfigErrors naming the file and the key.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from patrolbot.config import bounded, build, load_yaml
from patrolbot.errors import ConfigError
from patrolbot.paths import resolve_config

from .trajectories.reference import TS_DEFAULT


@dataclass(frozen=True)
class _LawLimits:
    """Limits every law shares: accelerations, and speeds (None: the robot's own)."""

    a_max: float = bounded(1.0, gt=0, unit="m/s^2")
    alpha_max: float = bounded(3.0, gt=0, unit="rad/s^2")
    v_max: float | None = bounded(None, gt=0, unit="m/s")
    w_max: float | None = bounded(None, gt=0, unit="rad/s")
    wheel_v_max: float | None = bounded(None, gt=0, unit="m/s")
    description: str = ""


@dataclass(frozen=True)
class SmcGains(_LawLimits):
    """The corrected law (controller-notes 2.3): the paper's gains plus phi1, phi2 and limits."""

    gamma1: float = bounded(0.75, gt=0, unit="1/s")
    gamma2: float = bounded(2.5, gt=0, unit="1/s")
    gamma0: float = bounded(4.5, gt=0, unit="1/m")
    q1: float = bounded(1.5, gt=0, unit="1/s")
    q2: float = bounded(0.75, gt=0, unit="1/s")
    p1: float = bounded(0.5, min=0, unit="m/s^2")
    p2: float = bounded(0.5, min=0, unit="rad/s^2")
    phi1: float = bounded(0.2, gt=0, unit="m/s")
    phi2: float = bounded(0.2, gt=0, unit="rad/s")
    c_min: float = bounded(0.2, gt=0, max=1.0)
    robust: bool = False
    delta1: float = bounded(0.144, min=0, max=0.99)  # d_alpha_max / alpha_nom (Table I)
    delta2: float = bounded(0.104, min=0, max=0.99)  # d_beta_max / beta_nom


@dataclass(frozen=True)
class SmcPaperGains(_LawLimits):
    """The paper's (25)-(29) as printed: one phi, the Table I uncertainty bounds."""

    gamma1: float = bounded(0.75, gt=0, unit="1/s")
    gamma2: float = bounded(2.5, gt=0, unit="1/s")
    gamma0: float = bounded(4.5, gt=0, unit="1/m")
    q1: float = bounded(1.5, gt=0, unit="1/s")
    q2: float = bounded(0.75, gt=0, unit="1/s")
    p1: float = bounded(0.5, min=0)
    p2: float = bounded(0.5, min=0)
    phi: float = bounded(0.2, gt=0)
    d_alpha_max: float = bounded(0.033, min=0)
    d_beta_max: float = bounded(0.12, min=0)
    c_min: float = bounded(0.2, gt=0, max=1.0)


@dataclass(frozen=True)
class KanayamaGains(_LawLimits):
    """Kanayama et al. 1990 scaled for a 10 Hz loop (controller-notes 3.2): Kx, Ky, Ktheta = 2 sqrt(Ky)."""

    kx: float = bounded(1.0, gt=0, unit="1/s")
    ky: float = bounded(6.4, gt=0, unit="1/m^2")
    ktheta: float = bounded(5.06, gt=0, unit="1/m")


Gains = SmcGains | SmcPaperGains | KanayamaGains

# law name -> (gains class, default gains file under configs/controllers/)
LAW_GAINS: dict[str, tuple[type, str]] = {
    "smc": (SmcGains, "smc"),
    "smc-paper-surface": (SmcGains, "smc"),
    "smc-paper": (SmcPaperGains, "smc-paper"),
    "kanayama": (KanayamaGains, "kanayama"),
}


def load_gains(law: str, name_or_path: str | Path | None = None, ts: float = TS_DEFAULT) -> Any:
    """Gains for `law` from configs/controllers/NAME.yaml (default: the law's own file) or a path."""
    if law not in LAW_GAINS:
        raise ConfigError(f"unknown controller {law!r}: known are {', '.join(LAW_GAINS)}")
    cls, default = LAW_GAINS[law]
    path = resolve_config("controllers", name_or_path or default)
    data = load_yaml(path)
    try:
        gains: Any = build(cls, data, str(path))
    except ConfigError:
        other = _fits_another_law(cls, data)
        if other is None:
            raise
        raise ConfigError(
            f"{path.name} holds {other} gains ({', '.join(_own_keys(LAW_GAINS[other][0]))}), not "
            f"gains for --controller {law}: run it with --controller {other}, or give {law} gains "
            f"(--gains {default}, the default)") from None
    check_gains(gains, ts, str(path))
    return gains


def _own_keys(cls: type) -> list[str]:
    """The keys of a gains class that are not the shared limits."""
    shared = {f.name for f in fields(_LawLimits)}
    return [f.name for f in fields(cls) if f.name not in shared]


def _fits_another_law(cls: type, data: dict[str, Any]) -> str | None:
    """The first law whose gains class accepts `data` when `cls` does not (a mismatched --gains)."""
    for law, (other, _) in LAW_GAINS.items():
        if other is cls:
            continue
        try:
            build(other, data, "gains")
        except ConfigError:
            continue
        return law
    return None


def check_gains(gains: Any, ts: float = TS_DEFAULT, where: str = "gains") -> None:
    """Discrete-time checks the field bounds cannot express (controller-notes E8)."""
    if isinstance(gains, SmcGains):
        pairs = [("phi1", gains.q1, gains.p1, gains.phi1), ("phi2", gains.q2, gains.p2, gains.phi2)]
    elif isinstance(gains, SmcPaperGains):
        pairs = [("phi", gains.q1, gains.p1, gains.phi), ("phi", gains.q2, gains.p2, gains.phi)]
    else:
        if gains.kx * ts >= 1.0:
            raise ConfigError(f"{where}: kx: kx*Ts = {gains.kx * ts:.3g} must be < 1 at Ts = {ts:g} s")
        return
    for key, q, p, phi in pairs:
        rate = (q + p / phi) * ts
        if rate >= 1.0:
            raise ConfigError(
                f"{where}: {key}: {phi:g} is too thin a boundary layer: (Q + P/{key})*Ts = {rate:.3g} "
                f"must be < 1 at Ts = {ts:g} s (use {key} >= {p / (1.0 / ts - q):.3g})"
            )


def gains_as_dict(gains: Any) -> dict[str, Any]:
    """Plain mapping of a gains object (for logs and reports)."""
    return {f.name: getattr(gains, f.name) for f in fields(gains)}
