"""The bundled configuration files (YAML, JSON5, the systemd unit).

Installed as the package `patrolbot._configs` (see setup.py); read only through patrolbot.paths,
which searches the user's folders (--configs, $PATROLBOT_CONFIGS, /etc/patrolbot) first.
"""
