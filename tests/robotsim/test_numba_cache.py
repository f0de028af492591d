"""robotsim._numba_cache: a module's numba cache goes when a file it depends on changes."""

from __future__ import annotations

from pathlib import Path

from robotsim import _jit
from robotsim._numba_cache import drop_stale


def test_the_cache_follows_its_dependencies(tmp_path: Path) -> None:
    module = tmp_path / "_kern.py"
    module.write_text("# kernels\n")
    dep = tmp_path / "types.py"
    dep.write_text("class A: ...\n")
    cache = tmp_path / "__pycache__"
    entries = [cache / "_kern.k-1.py311.nbi", cache / "_kern.k-1.py311.1.nbc"]
    other = cache / "other.k-1.py311.nbi"

    def fill() -> None:
        cache.mkdir(exist_ok=True)
        for f in (*entries, other):
            f.write_text("")

    fill()
    drop_stale(str(module), [str(dep)])  # no digest kept yet: dropped
    assert not any(f.exists() for f in entries) and other.exists()
    fill()
    drop_stale(str(module), [str(dep)])  # the same files: kept
    assert all(f.exists() for f in entries)
    dep.write_text("class A:\n    x: int\n")
    drop_stale(str(module), [str(dep)])  # a dependency changed: dropped
    assert not any(f.exists() for f in entries) and other.exists()


def test_the_kernels_depend_on_the_named_tuples_modules() -> None:
    names = {Path(f).name for f in _jit.KERNEL_TYPES}
    assert names == {"observation.py", "robot.py", "sensors.py", "target.py"}
    assert all(Path(f).is_file() for f in _jit.KERNEL_TYPES)
