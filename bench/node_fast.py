"""Benchmark: ``sim`` in fast mode publishing every topic every step, 60 sim seconds.

Prints one JSON line with ``real_time_factor`` (target >= 10).
"""

import json
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _ros_bench import domain, run_sim  # noqa: E402

SIM_SECONDS = float(os.environ.get('BENCH_FAST_SECONDS', '60'))


def main():
    s = run_sim({'mode': 'fast', 'duration': SIM_SECONDS, 'publish_rate': 0.0}, domain(),
                timeout=3600)
    print(json.dumps({'bench': 'node_fast', 'real_time_factor': round(s['real_time_factor'], 3),
                      'target_real_time_factor': 10, 'sim_seconds': SIM_SECONDS,
                      'steps_per_s': round(s['steps_per_s'], 1)}))


if __name__ == '__main__':
    main()
