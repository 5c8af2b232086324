"""The compiled objects kept between processes (docs/conventions.md U10)."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from pneuforce import _jitcc, jit

needs_gcc = pytest.mark.skipif(not jit.jit_available(), reason="no C compiler")


def _stub_compiler(tmp_path, link: bool = False) -> Path:
    """A compiler (or, with ``link``, a linker) that counts its calls and writes an 'object' holding the source (a
    'library' holding the object)."""
    cc = tmp_path / ("ld.sh" if link else "cc.sh")
    take = '*.o) src="$1";;' if link else '-c) src="$2"; shift;;'
    cc.write_text('#!/bin/sh\necho x >> "$(dirname "$0")/calls"\nsrc=""; out=""\n'
                  f'while [ $# -gt 0 ]; do case "$1" in -o) out="$2"; shift;; {take} esac; shift; done\n'
                  'cp "$src" "$out"\n')
    cc.chmod(0o755)
    return cc


def _calls(tmp_path) -> int:
    f = tmp_path / "calls"
    return len(f.read_text().split()) if f.exists() else 0


def test_the_same_source_is_compiled_once_and_another_source_again(tmp_path):
    """The script on a stub compiler: the second call with the same source and flags copies the stored object (the
    compiler is not called again) and gives the same bytes; a changed source or flag is a miss."""
    cc, cache = _stub_compiler(tmp_path), tmp_path / "cache"
    src = tmp_path / "a.c"
    src.write_text("int f(void) { return 1; }\n")

    def run(out, *flags):
        return _jitcc.main([str(cache), str(cc), *flags, "-fPIC", "-c", str(src), "-o", str(tmp_path / out)])

    assert run("1.o", "-O1") == 0 and _calls(tmp_path) == 1
    assert run("2.o", "-O1") == 0 and _calls(tmp_path) == 1
    assert (tmp_path / "2.o").read_bytes() == src.read_bytes()
    assert run("3.o", "-O2") == 0 and _calls(tmp_path) == 2
    src.write_text("int f(void) { return 2; }\n")
    assert run("4.o", "-O1") == 0 and _calls(tmp_path) == 3
    assert (tmp_path / "4.o").read_bytes() == src.read_bytes()
    assert len(list(cache.glob("*.o"))) == 3 and not list(cache.glob("*.part"))


def test_the_same_object_is_linked_once_and_another_object_again(tmp_path):
    """``--link``: CasADi's link of an object (``cc obj.o -o lib.so -shared``) keyed by the object's bytes and the
    flags; the second link of the same bytes copies the stored library (the stub is not called), a changed object
    or flag links again."""
    cc, cache = _stub_compiler(tmp_path, link=True), tmp_path / "cache"
    obj = tmp_path / "a.o"
    obj.write_bytes(b"object 1")

    def run(out, *flags):
        return _jitcc.main(["--link", str(cache), str(cc), str(obj), "-o", str(tmp_path / out), *flags])

    assert run("1.so", "-shared") == 0 and _calls(tmp_path) == 1
    assert run("2.so", "-shared") == 0 and _calls(tmp_path) == 1
    assert (tmp_path / "2.so").read_bytes() == b"object 1"
    assert run("3.so", "-shared", "-s") == 0 and _calls(tmp_path) == 2
    obj.write_bytes(b"object 2")
    assert run("4.so", "-shared") == 0 and _calls(tmp_path) == 3
    assert (tmp_path / "4.so").read_bytes() == b"object 2"
    assert len(list(cache.glob("*.so"))) == 3 and not list(cache.glob("*.part"))


def test_a_failed_compilation_stores_nothing_and_passes_its_code_on(tmp_path):
    cc = tmp_path / "fail.sh"
    cc.write_text("#!/bin/sh\nexit 3\n")
    cc.chmod(0o755)
    src = tmp_path / "a.c"
    src.write_text("int f(void);\n")
    code = _jitcc.main([str(tmp_path / "cache"), str(cc), "-c", str(src), "-o", str(tmp_path / "a.o")])
    assert code == 3
    assert not (tmp_path / "cache").exists() or not list((tmp_path / "cache").iterdir())


def test_the_cache_keeps_the_most_recently_used(tmp_path, monkeypatch):
    monkeypatch.setattr(_jitcc, "MAX_ENTRIES", 2)
    cc, cache = _stub_compiler(tmp_path), tmp_path / "cache"
    for k in range(4):
        src = tmp_path / f"s{k}.c"
        src.write_text(f"int f{k};\n")
        os.utime(cc)  # the compiler's identity unchanged: its size and mtime in whole seconds
        assert _jitcc.main([str(cache), str(cc), "-c", str(src), "-o", str(tmp_path / f"s{k}.o")]) == 0
    assert len(list(cache.glob("*.o"))) == 2


def test_the_cache_can_be_turned_off_and_moved(tmp_path, monkeypatch):
    monkeypatch.setenv("PNEUFORCE_JIT_CACHE", "off")
    assert jit.jit_cache_directory() is None
    assert jit.jit_options()["jit_options"]["compiler"] == "gcc"
    monkeypatch.setenv("PNEUFORCE_JIT_CACHE", str(tmp_path / "c"))
    assert jit.jit_cache_directory() == str(tmp_path / "c")
    assert jit.jit_options()["jit_options"]["compiler"].endswith(f"{tmp_path / 'c'} gcc")


PROGRAM = """
import casadi as ca
from pneuforce.jit import jit_options
x = ca.SX.sym("x", 3)
f = ca.Function("f", [x], [ca.sin(x) * x[0] + ca.exp(x[1])], jit_options())
J = f.jacobian()
print(repr(float(f([0.3, 0.2, 0.1])[2])), repr(float(J([0.3, 0.2, 0.1], 0)[2, 0])))
"""


def _run_twice(tmp_path, program: str) -> None:
    """``program`` in two processes with one cache folder: the second finds every object and every linked library
    the first stored (the same files: a miss would replace them by new ones) and prints the same numbers to the
    last digit."""
    env = {**os.environ, "PNEUFORCE_JIT_CACHE": str(tmp_path / "cache")}

    def stored(pattern):
        return {p.name: p.stat().st_ino for p in (tmp_path / "cache").glob(pattern)}

    out1 = subprocess.run([sys.executable, "-c", program], env=env, capture_output=True, text=True, check=True)
    first = stored("*.o"), stored("*.so")
    out2 = subprocess.run([sys.executable, "-c", program], env=env, capture_output=True, text=True, check=True)
    assert all(first) and (stored("*.o"), stored("*.so")) == first
    assert out1.stdout == out2.stdout and out1.stdout.strip()


@needs_gcc
def test_a_second_process_loads_what_the_first_compiled(tmp_path):
    """Two processes compile the same Function through CasADi's jit with one cache folder and evaluate it and its
    Jacobian: the second finds the objects (the same files: a miss would replace them by new ones) and prints the
    same numbers to the last digit."""
    _run_twice(tmp_path, PROGRAM)


def test_sources_that_differ_only_by_their_file_stem_share_an_object(tmp_path):
    """CasADi names an integrator's generated code after its random temporary file (the prefix of its static names
    and of three exported version functions): two such sources that differ in nothing else are one object; a
    source that differs elsewhere, or whose stem is a name it calls, is another."""
    cc, cache = _stub_compiler(tmp_path), tmp_path / "cache"

    def source(stem, body="return 1;"):
        src = tmp_path / f"{stem}.c"
        src.write_text(f"#define CASADI_PREFIX(ID) {stem}_ ## ID\nint {stem}_casadi_int_size(void) {{ {body} }}\n"
                       f"int dae(void) {{ {body} }}\n")
        return src

    def run(src):
        return _jitcc.main([str(cache), str(cc), "-O1", "-c", str(src), "-o", str(src.with_suffix(".o"))])

    assert run(source("jit_tmpAbC123")) == 0 and _calls(tmp_path) == 1
    assert run(source("jit_tmpXyZ789")) == 0 and _calls(tmp_path) == 1  # only the stem differs: a hit
    assert (tmp_path / "jit_tmpXyZ789.o").read_bytes() == (tmp_path / "jit_tmpAbC123.o").read_bytes()
    assert run(source("jit_tmpQqQ000", "return 2;")) == 0 and _calls(tmp_path) == 2  # the code differs: a miss


DAE_PROGRAM = """
import casadi as ca
from pneuforce.jit import compiled_integrator
x, p = ca.SX.sym("x", 2), ca.SX.sym("p")
dae = {"x": x, "p": p, "ode": ca.vertcat(x[1], -p * ca.sin(x[0]) - 0.1 * x[1])}
F = compiled_integrator("pend", "idas", dae, 0.0, [0.5, 1.0], {"abstol": 1e-10, "reltol": 1e-10})
r = F(x0=[1.0, 0.0], p=9.81)["xf"].full()
print(repr(float(r[0, 1])), repr(float(r[1, 1])))
"""


@needs_gcc
def test_an_integrator_compiled_as_a_whole_is_found_by_the_next_process(tmp_path):
    """A whole integrator compiled in two processes (each names its generated file at random): the second links the
    objects the first stored (the same files) and integrates to the same numbers to the last digit."""
    _run_twice(tmp_path, DAE_PROGRAM)


def test_each_process_compiles_in_its_own_folder_and_a_gone_process_folder_is_removed(tmp_path, monkeypatch):
    """compiled_integrator tells its own generated files by what appears in the jit folder during its build, so the
    folder is the process's own (a shared one let a test worker remove another's working copy while gcc read it);
    a folder left by a process that is gone is removed by the next process, a live one's is kept."""
    monkeypatch.setattr(jit.tempfile, "gettempdir", lambda: str(tmp_path))
    monkeypatch.setattr(jit, "_CLEANED", set())
    root = Path(jit._jit_root())
    gone = 2**22 + 12345  # above the largest pid_max Linux allows (2**22): no process has it
    assert not jit._pid_alive(gone)
    (root / f"p{gone}").mkdir(parents=True)
    (root / f"p{gone}" / "jit_tmp_x.c").write_text("/* left by a killed process */\n")
    (root / f"p{os.getppid()}").mkdir()  # the parent is alive
    folder = jit.jit_directory()
    assert Path(folder) == root / f"p{os.getpid()}" and Path(folder).is_dir()
    assert not (root / f"p{gone}").exists() and (root / f"p{os.getppid()}").exists()
    child = subprocess.run([sys.executable, "-c", "import tempfile, sys; tempfile.tempdir = sys.argv[1]; "
                            "from pneuforce import jit; print(jit.jit_directory())", str(tmp_path)],
                           capture_output=True, text=True, check=True).stdout.strip()
    assert Path(child).parent == root and Path(child) != Path(folder)
    monkeypatch.setattr(jit, "_CLEANED", set())
    jit._clean_stale(str(root))  # what the next process does first
    assert not Path(child).exists() and Path(folder).exists(), "a gone process's folder is removed, a live one's kept"
