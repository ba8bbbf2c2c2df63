"""The ROS domains tests and benchmarks run on: distinct across processes, in 1..100."""

import subprocess
import sys

from maglev_sim_ros.ros.isolation import held_domain, release_domains


def test_held_domains_are_distinct_in_range_and_not_given_to_another_process():
    mine = {held_domain() for _ in range(5)}
    assert len(mine) == 5 and all(1 <= d <= 100 for d in mine)
    code = ('from maglev_sim_ros.ros.isolation import held_domain\n'
            'print(" ".join(str(held_domain()) for _ in range(20)))')
    theirs = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                            check=True, timeout=60).stdout.split()
    assert len(set(theirs)) == 20 and not mine & {int(d) for d in theirs}
    release_domains()
    # given back: another process can now hold each of them (it could not before)
    code = ('import sys\n'
            'from domain_coordinator import domain_id\n'
            'for d in map(int, sys.argv[1:]):\n'
            '    with domain_id(lambda d=d: d) as got:\n'
            '        assert got == d\n')
    subprocess.run([sys.executable, '-c', code, *map(str, mine)], check=True, timeout=60)
