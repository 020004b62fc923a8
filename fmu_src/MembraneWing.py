"""MembraneWing solver worker: the Python side of MembraneWing.fmu.

The FMU's native FMI layer (native/, binaries/linux64/MembraneWing.so)
starts this script once per instance, in a process of its own:

    <python> MembraneWing.py <resources folder>      protocol on file descriptor 3

and talks to it over a socket, one text line per message. All physics lives in
membrane_core (membrane_core.fmi, membrane_core.cosim), which travels in the FMU's
resources together with the case file; this script only maps the lines to those calls.

    worker -> layer at start:  var T C V MIN MAX NAME START   (one per variable, in value-reference order)
                               ready | fail MESSAGE
    layer -> worker:           init VALUES | step T H VALUES | reset | getstate | setstate STATE | quit
    worker -> layer, reply:    log LEVEL MESSAGE ... then  end STATUS [VALUES | STATE]

T is R, I, B or S (Real, Integer, Boolean, String); C is p, i or o (parameter, input,
output); V is f, c or d (fixed, continuous, discrete); MIN/MAX are numbers or "-".
VALUES are every variable's value in value-reference order (reals as Python repr,
booleans 0/1, strings and MESSAGE and STATE hex-encoded UTF-8, "-" for empty). STATUS is
ok, warning, discard or error. No exception leaves this script: one becomes `end error`
with a message, and the layer decides the FMI status.
"""
from __future__ import annotations

import json
import os
import sys
import traceback

# One BLAS thread: the worker runs one solve at a time, and on a shared machine a BLAS
# thread pool per FMU instance only oversubscribes the cores. A caller that set it keeps its choice.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

HERE = os.path.dirname(os.path.abspath(__file__))


def hexa(text: str) -> str:
    return text.encode("utf-8").hex() or "-"


def unhex(token: str) -> str:
    return "" if token == "-" else bytes.fromhex(token).decode("utf-8")


def number(value) -> str:
    return "-" if value is None else repr(float(value))


class Worker:
    def __init__(self, reader, writer, resources: str):
        from membrane_core import fmi

        self.fmi = fmi
        self.reader, self.writer = reader, writer
        self.model = fmi.load_model(resources)
        self.variables = self.model.variables

    # ------------------------------------------------------------------ encoding
    def encode(self, v, value) -> str:
        if v.type == "String":
            return hexa(str(value))
        if v.type == "Boolean":
            return "1" if value else "0"
        if v.type == "Integer":
            return str(int(value))
        return repr(float(value))

    def decode(self, v, token: str):
        if v.type == "String":
            return unhex(token)
        if v.type == "Boolean":
            return token != "0"
        if v.type == "Integer":
            return int(token)
        return float(token)

    def send(self, line: str) -> None:
        self.writer.write(line.encode("ascii") + b"\n")
        self.writer.flush()

    def announce(self) -> None:
        kinds = {"Real": "R", "Integer": "I", "Boolean": "B", "String": "S"}
        for v in self.variables:
            self.send(f"var {kinds[v.type]} {v.causality[0]} {v.variability[0]} {number(v.min)} {number(v.max)} "
                      f"{hexa(v.name)} {self.encode(v, v.start)}")
        self.send("ready")

    def take_values(self, tokens: list[str]) -> None:
        if len(tokens) != len(self.variables):
            raise ValueError(f"{len(tokens)} values for {len(self.variables)} variables")
        for v, token in zip(self.variables, tokens):
            if v.causality != "output":
                self.model.values[v.name] = self.decode(v, token)

    def values_line(self) -> str:
        return " ".join(self.encode(v, self.model.values[v.name]) for v in self.variables)

    # ------------------------------------------------------------------ requests
    def handle(self, words: list[str]) -> str:
        """Answer one request; returns the `end` line (log lines are sent on the way)."""
        verb, args = words[0], words[1:]
        if verb in ("init", "step"):
            self.take_values(args if verb == "init" else args[2:])
            outcome = (self.fmi.initialise if verb == "init" else self.fmi.step)(self.model)
            for level, text in outcome.messages:
                self.send(f"log {level} {hexa(text)}")
            return f"end {outcome.status} {self.values_line()}"
        if verb == "reset":
            self.fmi.reset(self.model)
            return f"end ok {self.values_line()}"
        if verb == "getstate":
            return "end ok " + hexa(json.dumps(self.fmi.save_state(self.model), allow_nan=False))
        if verb == "setstate":
            try:
                state = json.loads(unhex(args[0]))
                self.fmi.restore_state(self.model, state)
            except (ValueError, IndexError) as exc:
                self.send(f"log error {hexa(f'the FMU state does not fit this FMU: {exc}; state unchanged')}")
                return "end error"
            return f"end ok {self.values_line()}"
        self.send(f"log error {hexa(f'unknown request {verb!r}')}")
        return "end error"

    def serve(self) -> None:
        for raw in iter(self.reader.readline, b""):
            words = raw.decode("ascii").split()
            if not words:
                continue
            if words[0] == "quit":
                break
            try:
                reply = self.handle(words)
            except Exception as exc:  # the layer turns it into an FMI status; the worker goes on
                detail = " | ".join(traceback.format_exc().splitlines()[-3:])
                self.send(f"log error {hexa(f'internal error {type(exc).__name__}: {exc} ({detail})')}")
                reply = "end error"
            self.send(reply)


def main() -> int:
    resources = sys.argv[1] if len(sys.argv) > 1 else HERE
    # the protocol has file descriptor 3 to itself: anything printed goes to stderr
    reader, writer = os.fdopen(3, "rb"), os.fdopen(os.dup(3), "wb")
    try:
        os.dup2(2, 1)
    except OSError:   # the master closed its stderr: stray output goes nowhere
        os.dup2(os.open(os.devnull, os.O_WRONLY), 1)
    sys.path.insert(0, resources)   # the membrane_core bundled with the FMU, before any installed copy
    try:
        worker = Worker(reader, writer, resources)
    except Exception as exc:
        writer.write(b"fail " + hexa(f"the solver could not start: {type(exc).__name__}: {exc}").encode() + b"\n")
        writer.flush()
        return 1
    worker.announce()
    worker.serve()
    return 0


if __name__ == "__main__":
    sys.exit(main())
