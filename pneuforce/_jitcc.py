"""The C compiler CasADi's just-in-time option calls, with compiled objects kept on disk (docs/conventions.md U10).

CasADi compiles the plant (and each derivative of it an integrator asks for) with the shell compiler plugin, which
runs ``<compiler> <flags> -c <source.c> -o <object.o>`` and then links the object. The generated source of a
plant is the same text in every process (its file name carries a random suffix, its content does not), so this
script, given to CasADi as the compiler, looks the object up by a SHA-256 of the source, the flags and the
compiler's identity (its path, size and modification time) in the cache folder and copies it instead of compiling;
on a miss it runs the compiler and stores the object (written under a temporary name and renamed, so that another
process never sees half a file). The code CasADi generates for an integrator's functions (a structure's whole DAE,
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

import hashlib
import os
import shutil
import subprocess
import sys
import tempfile

#: the cache keeps at most this many objects (the oldest go first)
MAX_ENTRIES = 400


def _compiler_identity(cc: str) -> str:
    path = shutil.which(cc) or cc
    try:
        st = os.stat(path)
        return f"{os.path.realpath(path)}:{st.st_size}:{int(st.st_mtime)}"
    except OSError:
        return path


def _prune(folder: str) -> None:
    entries = [e for e in os.scandir(folder) if e.name.endswith(".o")]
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


def main(argv: list[str]) -> int:
    folder, cc, args = argv[0], argv[1], argv[2:]
    run = [cc, *args]
    try:
        i_c, i_o = args.index("-c"), args.index("-o")
        source, obj = args[i_c + 1], args[i_o + 1]
        with open(source, "rb") as f:
            text = f.read()
    except (ValueError, IndexError, OSError):
        return subprocess.call(run)
    flags = [a for k, a in enumerate(args) if k not in (i_c, i_c + 1, i_o, i_o + 1)]
    key = hashlib.sha256("\0".join([_compiler_identity(cc), *flags]).encode() + b"\0"
                         + _keyed_text(text, source)).hexdigest()
    cached = os.path.join(folder, key + ".o")
    if os.path.isfile(cached):
        try:
            shutil.copyfile(cached, obj)
            os.utime(cached)  # recently used: kept by the pruning
            return 0
        except OSError:
            pass
    code = subprocess.call(run)
    if code == 0:
        tmp = None
        try:
            os.makedirs(folder, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=folder, suffix=".part")
            os.close(fd)
            shutil.copyfile(obj, tmp)
            os.replace(tmp, cached)
            tmp = None
            _prune(folder)
        except OSError:
            pass
        finally:
            if tmp is not None and os.path.exists(tmp):
                os.remove(tmp)
    return code


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
