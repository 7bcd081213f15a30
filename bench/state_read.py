"""What reading one plant/state costs: rclpy's PlantState against the nodes' StateSample.

Run: ``python bench/state_read.py [--n N]`` (after ``. bin/env.sh``; not a test). Both read
the same CDR bytes (a 3-state sample, as Example 2's): ``deserialize_message`` builds the
rosidl message, as a subscription without ``raw`` does; ``common.StateSample`` is what the
ESO and the controller build from a raw subscription. Prints one JSON document of
microseconds per read, the median of five rounds of ``N`` reads.
"""

from __future__ import annotations

import argparse
import json
import statistics
import timeit

from rclpy.serialization import deserialize_message

from sccdc_controller.app import guarded
from sccdc_controller.nodes import cdr, common
from sccdc_msgs.msg import PlantState


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=20_000)
    args = ap.parse_args()
    if args.n < 1:
        ap.error(f"--n {args.n}: valid: 1 or more")
    msg = PlantState(seq=5, x=[0.1, 1.5708, 0.0], delta=[0.0, 0.1, 0.2], u_applied=0.3)
    data = cdr.encode(msg)

    def per_read_us(fn: object) -> float:
        rounds = timeit.repeat(fn, number=args.n, repeat=5)  # type: ignore[arg-type]
        return round(statistics.median(rounds) / args.n * 1e6, 2)

    print(json.dumps({"n": args.n,
                      "rclpy_plantstate_us": per_read_us(lambda: deserialize_message(data, PlantState)),
                      "state_sample_us": per_read_us(lambda: common.StateSample(data))}))
    return 0


if __name__ == "__main__":
    raise SystemExit(guarded("bench/state_read.py", main))
