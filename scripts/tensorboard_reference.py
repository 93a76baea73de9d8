"""Reference TensorBoard event file for crates/rlforge-agents/src/tensorboard.rs.

Writes the scalars below with TensorBoard's own protobuf classes and RecordWriter
(`pip install tensorboard`, tested with 2.22.0), at fixed wall times, to
crates/rlforge-run/tests/data/tensorboard/reference.tfevents. The Rust test
`tensorboard_bytes_equal_the_python_reference` writes the same events and asserts byte
equality. With `--read FILE`, parses FILE back with TensorBoard's reader instead and
prints every scalar (used once on a file written by rlforge).

    python scripts/tensorboard_reference.py            # regenerate the reference
    python scripts/tensorboard_reference.py --read runs/<run>/events.out.tfevents.*
"""

import io
import sys
from pathlib import Path

from tensorboard.compat.proto import event_pb2, summary_pb2
from tensorboard.summary.writer.record_writer import RecordWriter

# (wall_time, step, [(tag, value), ...]); the same table is in the Rust test.
EVENTS = [
    (1700000000.5, 0, [("rollout/ep_rew_mean", 0.0)]),
    (1700000001.25, 256, [("rollout/ep_rew_mean", 22.5), ("train/loss", -0.0123)]),
    (1700000002.0, 512, [("train/approx_kl", 1.5e-3), ("train/entropy", 0.6875)]),
    (1700000003.75, 100000, [("eval/mean_reward", 500.0), ("eval/std_reward", 0.0)]),
    (1700000004.0, 2**40, [("big/step", -3.25)]),
]
START = 1700000000.0


def reference_bytes() -> bytes:
    buf = io.BytesIO()
    w = RecordWriter(buf)
    w.write(event_pb2.Event(wall_time=START, file_version="brain.Event:2").SerializeToString())
    for wall, step, scalars in EVENTS:
        summary = summary_pb2.Summary(
            value=[summary_pb2.Summary.Value(tag=t, simple_value=v) for t, v in scalars]
        )
        w.write(event_pb2.Event(wall_time=wall, step=step, summary=summary).SerializeToString())
    w.flush()
    return buf.getvalue()


def read(path: str) -> None:
    from tensorboard.backend.event_processing.event_file_loader import EventFileLoader

    n = 0
    for event in EventFileLoader(path).Load():
        if event.HasField("file_version"):
            print("file_version", event.file_version)
        for v in event.summary.value:
            # The loader migrates simple_value summaries to tensors.
            value = v.simple_value if v.HasField("simple_value") else v.tensor.float_val[0]
            print(f"step {event.step} wall {event.wall_time:.3f} {v.tag} = {value}")
            n += 1
    print(f"{n} scalars read")


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "--read":
        read(sys.argv[2])
    else:
        out = Path(__file__).resolve().parent.parent / "crates/rlforge-run/tests/data/tensorboard/reference.tfevents"
        out.write_bytes(reference_bytes())
        print(f"wrote {out} ({out.stat().st_size} bytes)")
