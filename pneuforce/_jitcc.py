"""The C compiler CasADi's just-in-time option calls, with compiled objects kept on disk (docs/conventions.md U10).

CasADi compiles the plant (and each derivative of it an integrator asks for) with the shell compiler plugin, which
runs ``<compiler> <flags> -c <source.c> -o <object.o>`` and then links the object. The generated source of a
plant is the same text in every process (its file name carries a random suffix, its content does not), so this
script, given to CasADi as the compiler, looks the object up by a SHA-256 of the source, the flags and the
compiler's identity (its path, size and modification time) in the cache folder and copies it instead of compiling;
on a miss it runs the compiler and stores the object (written under a temporary name and renamed, so that another
process never sees half a file). Given ``--link``, it does the same for CasADi's link of that object into a shared
library, keyed by the object's bytes. The code CasADi generates for an integrator's functions (a structure's whole DAE,
the sine-stream's driven DAE) is named after its temporary file: the random stem is the prefix of its static
functions' names and of three exported functions nothing calls by name (``<stem>_casadi_version``, ``_int_size``,
``_real_size``; CasADi loads the functions by their own names). The key is therefore taken with the source's own
stem written out of it: sources that differ in nothing else share one object, whose code is the same. ccache would
do the same, but it is not on every machine, and CasADi's one-shot command lines are what it handles least well;
this needs nothing beyond Python's standard library (it is run as a script, without the package, to start
quickly).

Any argument it does not recognise, or any failure of the cache itself, falls through to the compiler as called.
"""

from __future__ import annotations

import os
import sys

#: the cache keeps at most this many objects (the oldest go first)
MAX_ENTRIES = 400


def _sha256():
    """SHA-256 without ``hashlib``'s OpenSSL binding, whose import was a tenth of a cached call (a script run by
    every compile of a process: its start-up is what a hit costs); the digest is the same."""
    try:
        from _sha256 import sha256  # Python <= 3.11
    except ImportError:
        try:
            from _sha2 import sha256  # Python >= 3.12
        except ImportError:
            from hashlib import sha256
    return sha256()


def _which(cc: str) -> str | None:
    """``shutil.which`` for a command name, without importing shutil (with ``re`` and ``fnmatch``, a sixth of a
    cached call's start-up)."""
    if os.sep in cc:
        return cc if os.access(cc, os.X_OK) else None
    for d in os.environ.get("PATH", os.defpath).split(os.pathsep):
        p = os.path.join(d or ".", cc)
        if os.path.isfile(p) and os.access(p, os.X_OK):
            return p
    return None


def _compiler_identity(cc: str) -> str:
    path = _which(cc) or cc
    try:
        st = os.stat(path)
        return f"{os.path.realpath(path)}:{st.st_size}:{int(st.st_mtime)}"
    except OSError:
        return path


def _prune(folder: str) -> None:
    entries = [e for e in os.scandir(folder) if e.name.endswith((".o", ".so"))]
    if len(entries) <= MAX_ENTRIES:
        return
    entries.sort(key=lambda e: e.stat().st_mtime)
    for e in entries[: len(entries) - MAX_ENTRIES]:
        try:
            os.remove(e.path)
        except OSError:
            pass


def _keyed_text(text: bytes, source: str) -> bytes:
    """The source as the key sees it: its file's stem, where it prefixes names (``<stem>_``), replaced by a token
    no C identifier holds."""
    stem = os.path.splitext(os.path.basename(source))[0].encode()
    return text.replace(stem + b"_", b"@stem@_") if len(stem) >= 6 else text


def _copy(src: str, dst: str) -> None:
    with open(src, "rb") as f:
        data = f.read()
    with open(dst, "wb") as f:
        f.write(data)


def _call(run: list[str]) -> int:
    import subprocess

    return subprocess.call(run)


def _store(folder: str, made: str, cached: str) -> None:
    """``made`` kept as ``cached``: written under a temporary name and renamed (another process never reads half a
    file)."""
    import tempfile

    tmp = None
    try:
        os.makedirs(folder, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=folder, suffix=".part")
        os.close(fd)
        _copy(made, tmp)
        os.replace(tmp, cached)
        tmp = None
        _prune(folder)
    except OSError:
        pass
    finally:
        if tmp is not None and os.path.exists(tmp):
            os.remove(tmp)


def _cached_run(folder: str, run: list[str], key: str, out: str, suffix: str) -> int:
    cached = os.path.join(folder, key + suffix)
    if os.path.isfile(cached):
        try:
            _copy(cached, out)
            os.utime(cached)  # recently used: kept by the pruning
            return 0
        except OSError:
            pass
    code = _call(run)
    if code == 0:
        _store(folder, out, cached)
    return code


def _compile(folder: str, cc: str, args: list[str]) -> int:
    run = [cc, *args]
    try:
        i_c, i_o = args.index("-c"), args.index("-o")
        source, obj = args[i_c + 1], args[i_o + 1]
        with open(source, "rb") as f:
            text = f.read()
    except (ValueError, IndexError, OSError):
        return _call(run)
    flags = [a for k, a in enumerate(args) if k not in (i_c, i_c + 1, i_o, i_o + 1)]
    h = _sha256()
    h.update("\0".join([_compiler_identity(cc), *flags]).encode() + b"\0" + _keyed_text(text, source))
    return _cached_run(folder, run, h.hexdigest(), obj, ".o")


def _link(folder: str, cc: str, args: list[str]) -> int:
    """``cc <object.o> -o <library.so> <flags>`` (CasADi's link of a compiled object): the library looked up by the
    object's bytes, the flags and the linker's identity. An object from the cache is the same bytes in every
    process, so its library is linked once per machine too."""
    run = [cc, *args]
    try:
        i_o = args.index("-o")
        out = args[i_o + 1]
        objs = [a for k, a in enumerate(args) if a.endswith(".o") and k != i_o + 1]
        if len(objs) != 1:
            return _call(run)
        with open(objs[0], "rb") as f:
            data = f.read()
    except (ValueError, IndexError, OSError):
        return _call(run)
    flags = [a for k, a in enumerate(args) if k not in (i_o, i_o + 1) and a != objs[0]]
    h = _sha256()
    h.update("\0".join(["link", _compiler_identity(cc), *flags]).encode() + b"\0" + data)
    return _cached_run(folder, run, h.hexdigest(), out, ".so")


def main(argv: list[str]) -> int:
    """``[--link] <cache folder> <compiler> <its arguments...>``: a compile (``-c``) or, with ``--link``, a link."""
    if argv and argv[0] == "--link":
        return _link(argv[1], argv[2], argv[3:])
    return _compile(argv[0], argv[1], argv[2:])


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
