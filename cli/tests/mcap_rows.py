"""Reads a skyloop recording as a third party would: with the Python `mcap`
package and its protobuf decoder (`mcap-protobuf-support`), from the schemas in
the file alone. The tests import it to check recordings against their runs."""

from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory


# A fixed-point field's suffix (its resolution), the SI suffix of its JSON twin,
# and the factor between them, as io/proto/skyloop.proto defines them.
SUFFIXES = [
    ("_umps", "_mps", 1e-6),
    ("_uradps", "_radps", 1e-6),
    ("_mmps2", "_mps2", 1e-3),
    ("_mradps2", "_radps2", 1e-3),
    ("_mmps", "_mps", 1e-3),
    ("_um", "_m", 1e-6),
    ("_urad", "_rad", 1e-6),
    ("_ua", "_a", 1e-6),
    ("_ns", "_us", 1e-3),
]
NOT_FINITE = -(2**31)


def si(name, value):
    """The JSON twin's name and value of a fixed-point field."""
    for suffix, unit, factor in SUFFIXES:
        if name.endswith(suffix):
            scale = lambda v: float("nan") if v == NOT_FINITE else v * factor
            value = [scale(v) for v in value] if isinstance(value, list) else (None if value is None else scale(value))
            return name[: -len(suffix)] + unit, value
    return name, value


def row(msg, log_time_ns):
    """Every field by name and in SI, as the JSON twin has them: unset optionals
    None, repeated as lists, and `time_s` from the log time."""
    d = {"time_s": log_time_ns / 1e9}
    for f in msg.DESCRIPTOR.fields:
        if f.containing_oneof is not None and not msg.HasField(f.name):
            v = None
        elif getattr(f, "is_repeated", None) or getattr(f, "label", 0) == 3:
            v = list(getattr(msg, f.name))
        else:
            v = getattr(msg, f.name)
        k, v = si(f.name, v)
        d[k] = v
    return d


def rows(path, topics):
    """(schema encoding, topic, fields) of every message on `topics`, in log-time order."""
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages(topics=topics):
            yield schema.encoding, channel.topic, row(decoded, message.log_time)
