"""A controller on the inline transport (protocol/transports/inline.py): the plant's thread
hands it each message and it answers at once, through its own Channel (the same codec and
lockstep checks as over TCP) and the same Session as run_controller. No thread of its own:
what would stop run_controller (BYE, an error) is kept in `result` / `error`.

    client = InlineController(make_controller("pd"), "inline://run", name="pd")
    ... the plant runs ...; client.error is None, client.result.steps_answered
"""
from __future__ import annotations

from protocol import errors as E
from protocol.channel import Channel, NotAStep
from protocol.endpoints import parse_endpoint
from protocol.handshake import answer_server_hello, take_welcome
from protocol.lockstep import Side, St
from protocol.transports import inline

from controller_client.client import STATE, ClientResult, Session, give_up
from controller_client.controller import Closes, Controller


class InlineController:
    def __init__(self, controller: Controller, endpoint: str, *, name: str = "controller",
                 token: bytes | None = None, standby: bool = False, shadow: bool = False, takeover: bool = False,
                 group: str | None = None):
        self.controller, self.name = controller, name
        self._hello = dict(name=name, role="controller", token=token, standby=standby, shadow=shadow,
                           takeover=takeover, group=group)
        self.session: Session | None = None
        self.result: ClientResult | None = None
        self.error: BaseException | None = None
        self.conn = inline.connect(parse_endpoint(endpoint), self._on_payload)
        self.ch = Channel(self.conn, Side.CLIENT)

    @property
    def done(self) -> bool:
        return self.result is not None or self.error is not None

    def _on_payload(self) -> None:
        ch = self.ch
        try:
            if self.session is not None:
                try:
                    k, y = ch.recv_step(0.0, STATE)
                except NotAStep as other:
                    if (result := self.session.other(other.message)) is not None:
                        self._finish(result)
                    return
                self.session.answer(k, y)
            elif ch.machine.state is St.AWAIT_SERVER_HELLO:
                answer_server_hello(ch, ch.recv(0.0), **self._hello)
            else:
                welcome = take_welcome(ch, ch.recv(0.0))
                self.session = Session(self.controller, ch, welcome, self.name, 0.0, 3600.0)
        except E.Rejected as e:
            self._finish(None, e)
        except BaseException as e:  # the plant learns it (ERROR) as from a remote controller
            give_up(ch, self.conn, e, self.name)
            self._finish(None, e)

    def _finish(self, result: ClientResult | None, error: BaseException | None = None) -> None:
        self.result, self.error = result, error
        self.conn.close()
        if isinstance(self.controller, Closes):
            self.controller.close()
