"""The telemetry message's codec: what an agent reports about itself at 100 Hz, agent i → server,
into the record only (no agent may read it)."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from swarm.messages import TELEMETRY_MAX_ROWS, Switch, Telemetry
from swarm.wire import (
    _F64,
    VERSION,
    ProtocolError,
    _array,
    _brief,
    _field,
    _float,
    _int,
    _loads,
    _packb,
    pack_array,
)

_CAUSE_MAX = 16  # characters of a switch's cause (its dimension's name)


def encode_telemetry(
    seq: int,
    t: float,
    wrench: ArrayLike | None,
    beliefs: ArrayLike,
    switches: tuple[Switch, ...] | list[Switch],
) -> bytes:
    b = np.asarray(beliefs, dtype=_F64).reshape(-1, 5)
    msg: dict[str, Any] = {
        "v": VERSION,
        "kind": "telemetry",
        "seq": seq,
        "t": t,
        "nb": int(b.shape[0]),
        "beliefs": pack_array(b),
        "switches": [
            [float(s.t), int(s.source), int(s.target), str(s.cause), float(s.wrench)] for s in switches
        ],
    }
    if wrench is not None:
        msg["wrench"] = pack_array(wrench)
    return _packb(msg)


def _switch(raw: Any) -> Switch:
    k = "telemetry"
    if not isinstance(raw, list) or len(raw) != 5:
        raise ProtocolError("type", f"{k}.switches: each is [t, from, to, cause, wrench], got {_brief(raw)}")
    t, source, target, cause, wrench = raw
    row = {"t": t, "from": source, "to": target, "wrench": wrench}
    out = Switch(
        _float(row, k, "t"), _int(row, k, "from"), _int(row, k, "to"), cause, _float(row, k, "wrench")
    )
    if not isinstance(cause, str) or not 0 < len(cause) <= _CAUSE_MAX:
        raise ProtocolError(
            "range", f"{k}.switches: a cause is 1 to {_CAUSE_MAX} characters, got {_brief(cause)}"
        )
    if max(out.source, out.target) > 64:
        raise ProtocolError("range", f"{k}.switches: context index above 64")
    return out


def decode_telemetry(payload: bytes) -> Telemetry:
    k = "telemetry"
    m = _loads(payload, k)
    nb = _int(m, k, "nb")
    switches = _field(m, k, "switches")
    if not isinstance(switches, list):
        raise ProtocolError("type", f"{k}.switches: expected a list, got {type(switches).__name__}")
    if nb > TELEMETRY_MAX_ROWS or len(switches) > TELEMETRY_MAX_ROWS:
        raise ProtocolError(
            "range", f"{k}: more than {TELEMETRY_MAX_ROWS} beliefs or switches in one message"
        )
    return Telemetry(
        seq=_int(m, k, "seq"),
        t=_float(m, k, "t"),
        wrench=_array(m, k, "wrench", 6) if "wrench" in m else None,
        beliefs=_array(m, k, "beliefs", 5 * nb).reshape(nb, 5),
        switches=tuple(_switch(s) for s in switches),
    )
