"""Reads a skyloop recording as a third party would: with the Python `mcap`
package and its protobuf decoder (`mcap-protobuf-support`), from the schemas in
the file alone. The tests import it to check recordings against their runs."""

from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory


def row(msg):
    """Every field by name, as the JSON twin has them: unset optionals None, repeated as lists."""
    d = {}
    for f in msg.DESCRIPTOR.fields:
        if f.containing_oneof is not None and not msg.HasField(f.name):
            d[f.name] = None
        elif getattr(f, "is_repeated", None) or getattr(f, "label", 0) == 3:
            d[f.name] = list(getattr(msg, f.name))
        else:
            d[f.name] = getattr(msg, f.name)
    return d


def rows(path, topics):
    """(schema encoding, topic, fields) of every message on `topics`, in log-time order."""
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, _, decoded in reader.iter_decoded_messages(topics=topics):
            yield schema.encoding, channel.topic, row(decoded)
