"""Admin connections: SWAP requests from `plant-server swap`, answered with SWAP_RESULT
once the stepping loop has applied (or refused) them. Runs on the connection's own
handshake thread, so a slow admin never stalls a step.

A SWAP may say how long its admin waits (`timeout`): when that passes before the swap took
effect, it is withdrawn (SWAP_RESULT ok = false) and never applied, so an admin's answer is
always the truth. Without one, the answer comes when the swap takes effect, is refused, or the
run ends (SPEC.md §4.8)."""
from __future__ import annotations

from typing import Callable

from protocol import errors as E
from protocol.messages import Swap, SwapResult

from plant_server.serving.roster import Roster, SwapRequest

ADMIN_IDLE_TIMEOUT = 3600.0  # s an admin connection may stay silent


def serve_admin(channel, hello, roster_for: Callable[[str | None], Roster | str], admins: list, rec,
                step_deadline: float, current_step) -> None:
    """`roster_for(group)`: the roster a SWAP for that channel group goes to (None: the run's only
    one), or why there is none, which the admin gets as SWAP_RESULT ok = false."""
    admins.append(channel)
    try:
        while True:
            try:
                m = channel.recv(ADMIN_IDLE_TIMEOUT)
            except E.PeerClosed:
                return
            if not isinstance(m, Swap):  # the table lets an admin send nothing else
                return
            roster = roster_for(m.group)
            if isinstance(roster, str):
                channel.send(SwapResult(False, m.to, m.at_step, None, roster))
                continue
            req = SwapRequest(m.to, m.at_step, f"admin {hello.name!r}")
            group = {} if m.group is None else {"group": m.group}
            rec.event("swap_requested", by=hello.name, to=m.to, at_step=m.at_step, now=current_step(),
                      timeout=m.timeout, **group)
            roster.request_swap(req)
            wait = ADMIN_IDLE_TIMEOUT if m.timeout is None else max(0.0, min(m.timeout, ADMIN_IDLE_TIMEOUT))
            if not req.done.wait(wait):
                why = f"not applied within the admin's {m.timeout:g} s: withdrawn, it will not happen"
                if req.withdraw(why if m.timeout is not None else "no decision within an hour: withdrawn"):
                    rec.event("swap_withdrawn", by=hello.name, to=m.to, at_step=m.at_step, now=current_step(),
                              **group)
                req.done.wait(2 * step_deadline + 1.0)  # claimed by the loop: its answer is a moment away
            channel.send(req.result or SwapResult(False, m.to, m.at_step, None, "the plant is stalled: no decision"))
    except E.PantocosimError as e:
        rec.event("admin_error", name=hello.name, error=str(e))
        channel.fail(e)
    finally:
        if channel in admins:
            admins.remove(channel)
        channel.close()
