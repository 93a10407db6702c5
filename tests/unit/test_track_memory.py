"""track's malloc tuning: glibc accepts the thresholds; elsewhere nothing is changed."""

import platform

from service.commands.track import retain_freed_memory


def test_the_thresholds_are_taken_where_glibc_runs() -> None:
    assert retain_freed_memory() is (platform.libc_ver()[0] == "glibc")
