"""The run log's protobuf messages for the tests' readers (PyPI `protobuf`, which
`mcap-protobuf-support` brings): the message classes of a schema's FileDescriptorSet, the
check that a message sets every field of its schema and no other, and a message as a dict.
"""
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory, unknown_fields

TIMESTAMP = "google.protobuf.Timestamp"


def message_class(schema: bytes, name: str):
    """The class of message `name` (a full name) of the FileDescriptorSet `schema`."""
    files = {f.name: f for f in descriptor_pb2.FileDescriptorSet.FromString(schema).file}
    pool, added = descriptor_pool.DescriptorPool(), set()

    def add(f):
        for dep in f.dependency:
            if dep in files and dep not in added:
                add(files[dep])
        pool.Add(f)
        added.add(f.name)

    for f in files.values():
        if f.name not in added:
            add(f)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(name))


def not_as_declared(msg, at=""):
    """What in `msg` (and the messages in it) is not as its schema declares, by path: a field
    with presence that is not set, or a field the schema does not have."""
    wrong = []
    if len(unknown_fields.UnknownFieldSet(msg)):
        wrong.append(f"{at or '.'}: fields the schema does not have")
    for f in msg.DESCRIPTOR.fields:
        if f.has_presence and not msg.HasField(f.name):
            wrong.append(f"{at}{f.name} is not set")
        elif f.message_type is not None:
            wrong += not_as_declared(getattr(msg, f.name), f"{at}{f.name}.")
    return wrong


def to_dict(msg):
    """`msg` as a dict: each number as it is (NaN too), a time as its nanoseconds, a message in
    it as a dict."""
    out = {}
    for f in msg.DESCRIPTOR.fields:
        v = getattr(msg, f.name)
        if f.message_type is not None:
            v = v.seconds * 1_000_000_000 + v.nanos if f.message_type.full_name == TIMESTAMP \
                else to_dict(v)
        out[f.name] = v
    return out
