"""Per-run credentials for the launcher's hub: only the run's own processes get a session, and only the
node whose job it is may publish a command or a pose input.

The launcher's hub is a zenoh router on ``tcp/127.0.0.1:PORT``, reachable by every local process. For
each run (``mesa-deploy sim`` and ``mesa-deploy robot``) the launcher generates one user name and one
random password (:mod:`secrets`, 192 bits) per **role** and writes, in ``RUN_DIR/zenoh/`` (folder mode
0700, files 0600):

* ``users.txt``: ``user:password`` per role, the hub's ``transport/auth/usrpwd/dictionary_file``;
* ``hub.json5``: the hub's overlay (that dictionary and the access control below);
* ``ROLE.json5``: the overlay of that role's processes (``transport/auth/usrpwd/user`` and ``password``).

An overlay is set over the base config (``ZenohSettings.config_overlay``): in robot mode with
``--zenoh-config`` the hardware profile stays the base (TLS, the hub's own user/password to the robot,
the robot link's access control), the run's overlay adds the loopback side.

Roles: ``policy`` (the policy node), ``sim`` (the simulator), ``node`` (every other node: map,
localization, detector, planner, recorder, live view). zenoh's usrpwd runs in the transport's open
handshake, so a session without one of these credentials is refused before it can declare or publish
anything; the hub's access control (subjects matched by ``usernames``, zenoh 1.10 ``access_control``)
then denies, per role, ``put`` / ``delete`` / ``reply`` received on the keys it does not own
(:data:`GUARDED`): the command (``cmd_vel`` and the policy's ``--cmd-topic``) is the policy's,
``goal_pose`` and ``initialpose`` are the sim's (the launcher's own session, which re-sends them after a
restart, is the hub itself and no transport of it). zenoh's rule: a deny matching the key wins over an
allow of the same subject, and of several subjects the first that allows wins, so each role's subject
names its user alone. Everything else is allowed (``**``). Tests: tests/reliability/test_run_auth.py,
tests/bus/test_security.py; what remains open is in docs/security.md.
"""

from __future__ import annotations

import json
import os
import secrets
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import ConfigError
from .config import ZenohSettings, load_zenoh_file

AUTH_DIR = "zenoh"
ROLES: tuple[str, ...] = ("node", "sim", "policy")
# Topic → the one role whose processes may publish it through the hub (the command topic: policy).
GUARDED: dict[str, str] = {"cmd_vel": "policy", "goal_pose": "sim", "initialpose": "sim"}
# What a role may not send on another role's key: data, its deletion, and a reply to a query for it.
GUARDED_MESSAGES: tuple[str, ...] = ("put", "delete", "reply")
# Everything a local process may do otherwise (zenoh 1.10 ACL message kinds).
ALL_MESSAGES: tuple[str, ...] = (
    "put",
    "delete",
    "declare_subscriber",
    "query",
    "declare_queryable",
    "reply",
    "liveliness_token",
    "liveliness_query",
    "declare_liveliness_subscriber",
)


def role_of(node: str) -> str:
    """The role of a node by its name (``policy``, ``sim``; any other node: ``node``)."""
    return node if node in ROLES else "node"


def guarded_keys(settings: ZenohSettings, topic: str) -> list[str]:
    """The zenoh key expressions of ``topic`` under the settings' key scheme and namespace."""
    from .topics import key_for, topic_table

    if settings.rmw == "zenoh":
        from .rmw_zenoh import topic_key_any_hash

        row = topic_table(settings.distro).get(topic) or topic_table(settings.distro)["cmd_vel"]
        key = topic_key_any_hash(settings.domain_id, topic, row.msgtype, settings.namespace)
        return [key.rsplit("/", 2)[0] + "/**"]  # any type and hash
    return [key_for(topic, settings.namespace)]


@dataclass(frozen=True)
class RunCredentials:
    """One run's user and password per role (never printed: ``repr`` hides the passwords)."""

    run_id: str
    passwords: tuple[tuple[str, str], ...]  # (role, password) for every role of ROLES

    @classmethod
    def generate(cls) -> RunCredentials:
        return cls(
            run_id=secrets.token_hex(4), passwords=tuple((r, secrets.token_urlsafe(24)) for r in ROLES)
        )

    def user(self, role: str) -> str:
        return f"mesa-{role}-{self.run_id}"

    def password(self, role: str) -> str:
        return dict(self.passwords)[role]

    def __repr__(self) -> str:
        return f"RunCredentials(users={[self.user(r) for r in ROLES]!r}, passwords=<hidden>)"

    def files(self, run_dir: Path | str) -> dict[str, Path]:
        """``{"hub": ..., ROLE: ...}``: the overlay files under ``run_dir``."""
        d = Path(run_dir) / AUTH_DIR
        return {"hub": d / "hub.json5", **{r: d / f"{r}.json5" for r in ROLES}}

    def hub_acl(self, settings: ZenohSettings, cmd_topic: str = "cmd_vel") -> dict[str, Any]:
        """The hub's ``access_control`` for the run's roles (see module doc); with a base config file
        (the hardware profile) its own rules, subjects and policies (the robot link) are kept and its
        default permission applies to transports no role matches."""
        owners = dict(GUARDED)
        owners[cmd_topic.strip("/")] = "policy"
        rules: list[dict[str, Any]] = [{"id": "run-local-all", "permission": "allow", "flows": ["ingress", "egress"],
                                        "messages": list(ALL_MESSAGES), "key_exprs": ["**"]}]  # fmt: skip
        subjects, policies = [], []
        for role in ROLES:
            keys = [
                k for topic, owner in owners.items() if owner != role for k in guarded_keys(settings, topic)
            ]
            rules.append({"id": f"run-not-{role}", "permission": "deny", "flows": ["ingress"],
                          "messages": list(GUARDED_MESSAGES), "key_exprs": sorted(set(keys))})  # fmt: skip
            subjects.append({"id": f"run-{role}", "usernames": [self.user(role)], "link_protocols": ["tcp"],
                             "interfaces": ["lo"]})  # fmt: skip
            policies.append({"id": f"run-{role}", "rules": ["run-local-all", f"run-not-{role}"],
                             "subjects": [f"run-{role}"]})  # fmt: skip
        acl: dict[str, Any] = {"enabled": True, "default_permission": "allow"}
        if settings.config_file:
            base = json.loads(
                load_zenoh_file(settings.config_file, settings.namespace).get_json("access_control")
            )
            if base.get("enabled"):
                acl["default_permission"] = base.get("default_permission") or "deny"
                rules += base.get("rules") or []
                subjects += base.get("subjects") or []
                policies += base.get("policies") or []
        return {**acl, "rules": rules, "subjects": subjects, "policies": policies}

    def write(
        self, run_dir: Path | str, settings: ZenohSettings | None = None, cmd_topic: str = "cmd_vel"
    ) -> dict[str, Path]:
        """Write the dictionary and every overlay (0600 in a 0700 folder); returns :meth:`files`.

        Raises:
            ConfigError: the folder cannot be written, or the base config file is invalid.
        """
        settings = settings or ZenohSettings()
        d = Path(run_dir) / AUTH_DIR
        files = self.files(run_dir)
        users = d / "users.txt"
        acl = self.hub_acl(settings, cmd_topic)
        try:
            d.mkdir(parents=True, exist_ok=True, mode=0o700)
            d.chmod(0o700)
            _write_private(users, "".join(f"{self.user(r)}:{self.password(r)}\n" for r in ROLES))
            _write_private(files["hub"], json.dumps({"transport": {"auth": {"usrpwd": {"dictionary_file": str(users)}}},
                                                     "access_control": acl}, indent=1))  # fmt: skip
            for role in ROLES:
                # a node's own session needs no access control: the hub enforces it, and the node's
                # only other link (the robot, as a fallback) refuses this user
                _write_private(files[role], json.dumps({
                    "transport": {"auth": {"usrpwd": {"user": self.user(role), "password": self.password(role)}}},
                    "access_control": {"enabled": False}}))  # fmt: skip
        except OSError as exc:
            raise ConfigError(
                f"{d}: cannot write the run's zenoh credentials ({exc.strerror or exc})"
            ) from exc
        return files

    def hub_base(self, base: ZenohSettings, run_dir: Path | str) -> ZenohSettings:
        """``base`` with the hub's overlay (for :func:`~mesa_deploy.bus.config.hub_settings`)."""
        return base.replace(config_overlay=str(self.files(run_dir)["hub"]))

    def node_base(self, base: ZenohSettings, run_dir: Path | str, role: str = "node") -> ZenohSettings:
        """``base`` with ``role``'s overlay (for :func:`~mesa_deploy.bus.config.node_settings`)."""
        return base.replace(config_overlay=str(self.files(run_dir)[role_of(role)]))


def _write_private(path: Path, text: str) -> None:
    """Create or truncate ``path`` with mode 0600 from the start (never briefly world-readable)."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as f:
        os.fchmod(f.fileno(), 0o600)
        f.write(text)
