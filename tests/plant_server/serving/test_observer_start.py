"""An observer admitted while the run ends: the end of the run (Observers.finish) must never see
its feed before the feed's thread has started (a churn of observers at the last step once
aborted a finished run with "cannot join thread before it is started")."""
import threading

from plant_server.serving import observers as obs
from protocol.channel import Channel
from protocol.endpoints import parse_endpoint
from protocol.lockstep import Side
from protocol.messages import PROTOCOL, Bye, Hello
from protocol.transports import listen
from protocol.transports.memory import connect


def test_the_run_ending_while_an_observer_is_admitted_waits_for_its_thread(monkeypatch):
    listener = listen("memory://observer-start")
    try:
        client = connect(parse_endpoint("memory://observer-start"), 1.0)
        server = listener.accept(1.0)
        channel = Channel(server, Side.SERVER)
        observers = obs.Observers(lambda kind, **fields: None)
        errors, ended, enders = [], [], []
        start = obs.ObserverFeed.start

        def finish_meanwhile(feed):
            """The run's end comes between the feed joining the run and its thread starting."""
            def end():
                try:
                    observers.finish(Bye("finished", {"steps": 1}))
                    ended.append(True)
                except Exception as e:  # noqa: BLE001 -- what the old code raised, recorded
                    errors.append(e)
            t = threading.Thread(target=end)
            enders.append(t)
            t.start()
            t.join(0.2)  # it blocks on the observers' lock, or (before) already ran
            start(feed)

        monkeypatch.setattr(obs.ObserverFeed, "start", finish_meanwhile)
        observers.add(channel, Hello(PROTOCOL, "observer", "late"))
        enders[0].join(5.0)
        assert errors == [] and ended == [True]
        client.close()
    finally:
        listener.close()
