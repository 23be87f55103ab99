"""The networked transports, by name: how the processes of one run reach each other.

A networked run has one meeting point. The process that owns the world is either alone
(its hosts are objects in the same process, over its one session), the hub the others
join (it listens on an endpoint: spawned hosts and hosts on other machines connect
there), or a member of a meeting point that runs elsewhere (it connects, as its hosts
do). A :class:`Link` says which, with the endpoints and the link security; it is a plain,
picklable value, so a spawned host gets its own. :func:`open_transport` opens a link
over the networked transport it names, as a :class:`~transport.base.Transport`.

The transports are listed in :data:`NETWORKS`, each by the module that holds its
:class:`Network`; the module is imported when a run first uses it, so nothing pays for a
transport it does not use. Adding a networked transport is its module and its line
there: the runtimes, the hosts and the command line's ``--transport`` take it from here.
"""

from __future__ import annotations

import importlib
import os
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal

if TYPE_CHECKING:  # (this module is light: the command line reads NETWORKS at once)
    import asyncio

    from transport.base import Transport

#: every networked transport: its name (``--transport``) -> ``module:class`` of its
#: :class:`Network`
NETWORKS: dict[str, str] = {
    "zenoh": "transport.zenoh_transport:ZenohNetwork",
}

#: how a process joins its run's meeting point (see the module's docstring)
Role = Literal["alone", "hub", "member"]


@dataclass(frozen=True)
class LinkSecurity:
    """The links' own security (all file paths; ``None``: not used): TLS certificates and
    user/password authentication. A run's key is apart from it
    (:class:`swarm.runtime.security.Security`); a plain router holds only this (it has no
    run key: it forwards signed frames). Each transport makes it its configuration."""

    tls_cert: str | None = None
    tls_key: str | None = None
    tls_ca: str | None = None
    auth_user: str | None = None
    auth_password: str | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if (self.tls_cert is None) != (self.tls_key is None):
            raise ValueError("--tls-cert and --tls-key go together")
        if (self.auth_user is None) != (self.auth_password is None):
            raise ValueError("--auth-user and --auth-password-file go together")
        for flag, path in (("--tls-cert", self.tls_cert), ("--tls-key", self.tls_key),
                           ("--tls-ca", self.tls_ca)):
            if path is not None and not os.path.isfile(path):
                raise ValueError(f"{flag} {path}: no such file")

    @property
    def links_secured(self) -> bool:
        return self.tls_cert is not None or self.tls_ca is not None

    def check_listen(self, listen: str) -> None:
        """A ``tls/`` endpoint to listen on needs a certificate and its key."""
        if listen.startswith("tls/") and self.tls_cert is None:
            raise ValueError(f"--listen {listen} needs --tls-cert and --tls-key")

    def link_security(self) -> LinkSecurity:
        """This security as a plain :class:`LinkSecurity` (a subclass's secrets left out)."""
        return LinkSecurity(self.tls_cert, self.tls_key, self.tls_ca, self.auth_user,
                            self.auth_password)


@dataclass(frozen=True)
class Link:
    """How one process joins its run over the networked transport ``network``: ``role``,
    the endpoints it listens on (a hub) or connects to (a member), and the links'
    security."""

    network: str
    role: Role = "alone"
    listen: tuple[str, ...] = ()
    connect: tuple[str, ...] = ()
    security: LinkSecurity = field(default_factory=LinkSecurity)

    def __post_init__(self) -> None:
        if self.network not in NETWORKS:
            raise ValueError(f"unknown networked transport {self.network!r}; valid: "
                             f"{', '.join(NETWORKS)}")
        if self.role == "hub" and not self.listen:
            raise ValueError("a hub needs an endpoint to listen on")
        if self.role == "member" and not self.connect:
            raise ValueError("a member needs an endpoint to connect to")

    @property
    def endpoint(self) -> str | None:
        """Where the run meets (``None`` when this process is alone)."""
        return (self.connect or self.listen or (None,))[0]

    def member(self) -> Link:
        """How another process of the run joins the same meeting point (a spawned host):
        as a member that connects where this one listens or connects."""
        if self.role == "alone":
            return self
        return Link(self.network, "member", connect=self.connect or self.listen,
                    security=self.security)


class Network(ABC):
    """A networked transport: what opens a :class:`Link` as a
    :class:`~transport.base.Transport`."""

    @abstractmethod
    def open(self, link: Link, loop: asyncio.AbstractEventLoop, *,
             echo: bool = True) -> Transport:
        """This process's transport for ``link``, its handlers run on ``loop``; a
        :class:`~transport.base.TransportError` of one line naming the endpoint if it
        cannot open. ``echo=False``: the process's own publications are not routed back
        to it (a host that hands its own batches to itself)."""

    @abstractmethod
    def free_endpoint(self) -> str:
        """An endpoint on the loopback that is free now: a hub's default."""

    def check(self) -> None:
        """A one-line :class:`~transport.base.TransportError` if this process's
        environment keeps the transport from opening (a run checks it before it starts
        any process, so that the one error is its own, not also each host's). Nothing,
        unless a transport has such a check."""
        return None


_opened: dict[str, Network] = {}


def network_of(name: str) -> Network:
    """The networked transport ``name`` (its module imported now, once); a ValueError
    listing the names otherwise."""
    net = _opened.get(name)
    if net is not None:
        return net
    where = NETWORKS.get(name)
    if where is None:
        raise ValueError(f"unknown networked transport {name!r}; valid: "
                         f"{', '.join(NETWORKS)}")
    module, _, cls = where.partition(":")
    net = _opened[name] = getattr(importlib.import_module(module), cls)()
    return net


def open_transport(link: Link, loop: asyncio.AbstractEventLoop, *,
                   echo: bool = True) -> Transport:
    """This process's transport for ``link`` (:meth:`Network.open` of its transport)."""
    return network_of(link.network).open(link, loop, echo=echo)
