"""A per-run credential for the launcher's hub: only the run's own processes get a session.

``mesa-deploy sim`` runs its hub (a zenoh router on ``tcp/127.0.0.1:PORT``) on a machine other users
and processes share; a loopback listener is reachable by every local process. For each run the
launcher generates a user name and a random password (:mod:`secrets`, 192 bits) and writes, in
``RUN_DIR/zenoh/`` (folder mode 0700, files 0600):

* ``users.txt``: ``user:password``, the hub's zenoh ``transport/auth/usrpwd/dictionary_file``;
* ``hub.json5``: the hub's config (that dictionary);
* ``node.json5``: every node's config (``transport/auth/usrpwd/user`` and ``password``).

zenoh's usrpwd authentication runs in the transport's open handshake, so a session without the
credential is refused before it can declare or publish anything (docs/security.md). What remains open
on a shared machine is listed there.
"""

from __future__ import annotations

import json
import os
import secrets
from dataclasses import dataclass
from pathlib import Path

from ..errors import ConfigError
from .config import ZenohSettings

AUTH_DIR = "zenoh"


@dataclass(frozen=True)
class RunCredentials:
    """One run's user and password (never printed: ``repr`` hides the password)."""

    user: str
    password: str

    @classmethod
    def generate(cls) -> RunCredentials:
        return cls(user=f"mesa-run-{secrets.token_hex(4)}", password=secrets.token_urlsafe(24))

    def __repr__(self) -> str:
        return f"RunCredentials(user={self.user!r}, password=<hidden>)"

    def files(self, run_dir: Path | str) -> tuple[Path, Path]:
        """(hub config, node config) paths under ``run_dir``."""
        d = Path(run_dir) / AUTH_DIR
        return d / "hub.json5", d / "node.json5"

    def write(self, run_dir: Path | str) -> tuple[Path, Path]:
        """Write the dictionary and both configs (0600 in a 0700 folder); returns (hub, node) configs.

        Raises:
            ConfigError: the folder cannot be written.
        """
        d = Path(run_dir) / AUTH_DIR
        hub, node = self.files(run_dir)
        users = d / "users.txt"
        try:
            d.mkdir(parents=True, exist_ok=True, mode=0o700)
            d.chmod(0o700)
            _write_private(users, f"{self.user}:{self.password}\n")
            _write_private(hub, json.dumps({"transport": {"auth": {"usrpwd": {"dictionary_file": str(users)}}}}))
            _write_private(node, json.dumps({"transport": {"auth": {"usrpwd": {"user": self.user,
                                                                                 "password": self.password}}}}))
        except OSError as exc:
            raise ConfigError(f"{d}: cannot write the run's zenoh credentials ({exc.strerror or exc})") from exc
        return hub, node

    def hub_base(self, base: ZenohSettings, run_dir: Path | str) -> ZenohSettings:
        """``base`` with the hub's config file (for :func:`~mesa_deploy.bus.config.hub_settings`)."""
        return base.replace(config_file=str(self.files(run_dir)[0]))

    def node_base(self, base: ZenohSettings, run_dir: Path | str) -> ZenohSettings:
        """``base`` with the nodes' config file (for :func:`~mesa_deploy.bus.config.node_settings`)."""
        return base.replace(config_file=str(self.files(run_dir)[1]))


def _write_private(path: Path, text: str) -> None:
    """Create or truncate ``path`` with mode 0600 from the start (never briefly world-readable)."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as f:
        os.fchmod(f.fileno(), 0o600)
        f.write(text)
