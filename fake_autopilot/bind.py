"""Binding every aircraft's two named links and describing them for the READY line.

Aircraft i gets a ``"gcs"`` link (the ``normal`` telemetry profile, for a ground station) and an
``"api"`` link (the ``onboard`` profile, for the offboard controller, with LOCAL_POSITION_NED
and ATTITUDE at the control rate), bound where the :class:`~fake_autopilot.config.PortPlan`
says. A port that cannot be bound is a :class:`~fake_autopilot.config.ConfigError` naming the
link, the aircraft and the address.
"""

from __future__ import annotations

from typing import Any

from fake_autopilot.aircraft import COMPID, Aircraft
from fake_autopilot.config import ConfigError, PortPlan
from fake_autopilot.link import Link, bind_link, is_loopback
from fake_autopilot.tlog import TlogWriter
from mavwire.codec import Codec, mavlink

__all__ = ["bind_links"]


async def bind_links(
    aircraft: list[Aircraft], ports: PortPlan, control_rate_hz: float, tlog: TlogWriter | None
) -> tuple[list[Link], list[dict[str, Any]]]:
    """Bind the gcs and api link of every aircraft; returns the links and one READY entry each.

    Datagrams from outside the loopback network are accepted only when ``ports`` binds a
    non-loopback address.
    """
    accept_foreign = not is_loopback(ports.bind_address)
    onboard_overrides = {
        mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: control_rate_hz,
        mavlink.MAVLINK_MSG_ID_ATTITUDE: control_rate_hz,
    }
    links: list[Link] = []
    described: list[dict[str, Any]] = []
    for i, ac in enumerate(aircraft):
        for name, local, remote, profile, overrides in (
            ("gcs", ports.gcs_local(i), ports.gcs_remote(), "normal", {}),
            ("api", ports.api_local(i), ports.api_remote(i), "onboard", onboard_overrides),
        ):
            link = Link(
                f"{name}{i}",
                Codec(ac.sysid, COMPID),
                remote,
                ac.on_link_messages,
                tlog=tlog,
                accept_foreign=accept_foreign,
            )
            try:
                await bind_link(link, local)
            except OSError as exc:
                raise ConfigError(
                    f"cannot bind the {name} link of aircraft {i} to {local}: {exc}"
                ) from exc
            links.append(link)
            ac.add_link(name, link, profile, overrides)
        gcs, api = ac.links["gcs"].link, ac.links["api"].link
        described.append(
            {
                "index": i,
                "sysid": ac.sysid,
                "gcs_port": gcs.local_address[1],
                "api_port": api.local_address[1],
                "gcs_remote": list(gcs.default_remote or ()) or None,
                "api_remote": list(api.default_remote or ()) or None,
            }
        )
    return links, described
