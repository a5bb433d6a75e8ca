"""Build the ahead-of-time simulator kernel (:mod:`valvectl.sim.aot`): numba's own code
generator compiles :func:`lanes_blocks` (lane blocks ``[g0, g1)`` of a chunk, each by
:func:`valvectl.sim.kernel.lanes_body`, exactly the body of the prange loop of
:func:`valvectl.sim.kernel.run_chunk_lanes`) for this CPU; its object code is emitted
position-independent and linked by the system C compiler, with a small C entry point,
into a shared library that a warm ``simulate`` loads with ctypes, without numba.

Only this module imports numba (it is imported to build). The library must be self-contained:
it is linked with ``-z defs`` (every symbol defined by the library, libm or libc), so a
kernel that needed numba's runtime (NRT allocation, helperlib, the Python C API) fails
to link and the caller falls back to the njit kernels. The one NRT reference left is
the destructor call in numba's inline ``NRT_decref``, reached only when a reference
count drops to zero: the kernel's arrays are views on caller memory without a meminfo
(NULL, for which ``NRT_decref`` returns at once), so it is never reached; the library
defines it as ``abort()`` (hidden) to be safe.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np
from numba import carray

from valvectl.sim.kernel import (
    N_SCRATCH_B,
    N_SCRATCH_F,
    N_SCRATCH_I,
    N_SCRATCH_U,
    lanes_body,
)

#: the C entry point of the library (its only exported symbol)
ENTRY = "valvectl_lanes_blocks"

# argument list of the entry point: (name, C type, numba type name)
ARGS = (
    ("u0", "double", "float64"),
    ("iu", "int64_t", "int64"),
    ("r0", "int64_t", "int64"),
    ("r1", "int64_t", "int64"),
    ("g0", "int64_t", "int64"),
    ("g1", "int64_t", "int64"),
    ("block", "int64_t", "int64"),
    ("seed", "int64_t", "int64"),
    ("kind", "int64_t", "int64"),
    ("method", "int64_t", "int64"),
    ("sigma", "double", "float64"),
    ("tau_c", "double", "float64"),
    ("spike_amp", "double", "float64"),
    ("spike_t", "double", "float64"),
    ("spike_w", "double", "float64"),
    ("abar", "double", "float64"),
    ("zeta", "double", "float64"),
    ("lam", "double", "float64"),
    ("dt", "double", "float64"),
    ("n_steps", "int64_t", "int64"),
    ("t_max", "double", "float64"),
    ("x_div", "double", "float64"),
    ("lanes", "int64_t", "int64"),
    ("sigma_q", "double", "float64"),
    ("out", "double *", "float64*"),
    ("steps", "int64_t *", "int64*"),
    ("f", "double *", "float64*"),
    ("u", "uint64_t *", "uint64*"),
    ("i", "int64_t *", "int64*"),
    ("b", "void *", "void*"),
)


def lanes_blocks(
    u0, iu, r0, r1, g0, g1, block, seed, kind, method, sigma, tau_c, spike_amp, spike_t,
    spike_w, abar, zeta, lam, dt, n_steps, t_max, x_div, lanes, sigma_q, out_p, steps_p,
    f_p, u_p, i_p, b_p,
):  # fmt: skip
    """Blocks ``g0 <= g < g1`` of the chunk ``r0 <= run < r1`` (blocks of ``block`` runs,
    as :func:`valvectl.sim.kernel.run_chunk_lanes`), results into ``out``/``steps``
    (``r1 - r0`` each, indexed ``run - r0``); ``f, u, i, b``: the scratch of
    :func:`valvectl.sim.kernel.lanes_body` (``N_SCRATCH_* x lanes``)."""
    n = r1 - r0
    out = carray(out_p, (n,))
    steps = carray(steps_p, (n,))
    f = carray(f_p, (N_SCRATCH_F, lanes))
    u = carray(u_p, (N_SCRATCH_U, lanes))
    i = carray(i_p, (N_SCRATCH_I, lanes))
    b = carray(b_p, (N_SCRATCH_B, lanes), np.bool_)
    sd = sigma * abs(u0)
    sd_q = sigma_q * abs(u0)
    amp = spike_amp * u0
    for g in range(g0, g1):
        a = r0 + g * block
        e = min(r1, a + block)
        lanes_body(
            u0, iu, a, e, out, steps, r0, lanes, seed, kind, method, sd, tau_c, amp,
            spike_t, spike_w, abar, zeta, lam, dt, n_steps, t_max, x_div, sd_q, f, u, i, b,
        )  # fmt: skip
    return 0


_C_ENTRY = r"""
#include <stdint.h>
#include <stdlib.h>

/* numba's calling convention: status (0 ok), pointer to the return value, pointer to
   the exception info, then the arguments */
extern int32_t numba_lanes_blocks(int64_t *ret, void **excinfo, {params})
    __asm__("{inner}");

/* reached only when an NRT reference count drops to zero: never (no meminfo here) */
__attribute__((visibility("hidden"))) void NRT_MemInfo_call_dtor(void *mi)
{{
    (void)mi;
    abort();
}}

/* 0: done; -1: the kernel reported an error (none is expected for validated inputs) */
int64_t {entry}({params})
{{
    int64_t ret = 0;
    void *exc = 0;
    int32_t status = numba_lanes_blocks(&ret, &exc, {names});
    if (status != 0 && status != -2)
        return -1;
    return ret;
}}
"""


class BuildError(RuntimeError):
    """The ahead-of-time kernel could not be built (the reason is the message)."""


def _compile():
    """Compile :func:`lanes_blocks` with numba (no C or Python wrapper): its library and
    the name of the compiled function."""
    from numba import types
    from numba.core import compiler, registry
    from numba.core.ccallback import _CFuncCompiler

    class _BareCompiler(_CFuncCompiler):
        def _customize_flags(self, flags):
            flags = super()._customize_flags(flags)
            flags.no_cfunc_wrapper = True
            return flags

    ty = {
        "float64": types.float64,
        "int64": types.int64,
        "float64*": types.CPointer(types.float64),
        "int64*": types.CPointer(types.int64),
        "uint64*": types.CPointer(types.uint64),
        "void*": types.voidptr,
    }
    sig = types.int64(*(ty[t] for _, _, t in ARGS))
    comp = _BareCompiler(
        lanes_blocks, registry.cpu_target, {"nopython": True}, {}, compiler.Compiler
    )
    from numba.core.compiler_lock import global_compiler_lock

    with global_compiler_lock:
        cres = comp.compile(sig.args, sig.return_type)
    return cres.library, cres.fndesc.llvm_func_name


def _object_code(library) -> bytes:
    """The library's final (optimised, linked) module as position-independent object code
    for the CPU and features numba compiled for."""
    import llvmlite.binding as ll
    from numba.core import config
    from numba.core.compiler_lock import global_compiler_lock

    with global_compiler_lock:
        library._ensure_finalized()
    cg = library.codegen
    tm = ll.Target.from_default_triple().create_target_machine(
        cpu=cg._get_host_cpu_name(),
        features=cg._tm_features,
        opt=config.OPT,
        reloc="pic",
        codemodel="default",
    )
    return tm.emit_object(library._final_module)


def codegen_tuple() -> dict:
    """What numba compiles for here (the tuple numba's cache index keys code by)."""
    import numba
    from numba.core.registry import cpu_target

    cg = cpu_target.target_context.codegen()
    triple, cpu, feats = cg.magic_tuple()
    return {"numba": numba.__version__, "triple": triple, "cpu": cpu, "features": feats}


def compiler() -> str | None:
    """The C compiler used to link (``CC``, else cc/gcc/clang on PATH), None if none."""
    cc = os.environ.get("CC")
    for c in ([cc] if cc else []) + ["cc", "gcc", "clang"]:
        p = shutil.which(c)
        if p:
            return p
    return None


def build(target: Path, key_info: dict) -> dict:
    """Build the library at ``target`` (written under a temporary name, then renamed:
    concurrent builders are safe) and its description beside it (``.json``); return the
    description. ``BuildError`` with the reason on any failure."""
    cc = compiler()
    if cc is None:
        raise BuildError("no C compiler (cc, gcc or clang) on PATH")
    t0 = time.perf_counter()
    try:  # a folder we cannot write: fail before compiling
        target.parent.mkdir(parents=True, exist_ok=True)
        tmpdir = tempfile.TemporaryDirectory(dir=target.parent, prefix=".build-")
    except OSError as exc:
        raise BuildError(f"cannot write {target.parent}: {exc.strerror or exc}") from None
    with tmpdir as tmp:
        tmpd = Path(tmp)
        library, inner = _compile()
        obj = _object_code(library)
        params = ", ".join(f"{c} {n}" for n, c, _ in ARGS)
        names = ", ".join(n for n, _, _ in ARGS)
        src = _C_ENTRY.format(params=params, names=names, inner=inner, entry=ENTRY)
        (tmpd / "kernel.o").write_bytes(obj)
        (tmpd / "entry.c").write_text(src)
        (tmpd / "exports.map").write_text(f"{{ global: {ENTRY}; local: *; }};\n")
        so = tmpd / "lib.so"
        cmd = [
            cc, "-shared", "-fPIC", "-O2", "-o", str(so), str(tmpd / "entry.c"),
            str(tmpd / "kernel.o"), "-Wl,-z,defs", "-Wl,-z,noexecstack",
            f"-Wl,--version-script={tmpd / 'exports.map'}", "-lm",
        ]  # fmt: skip
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
        if r.returncode != 0:
            raise BuildError(f"linking failed ({' '.join(cmd[:1])}): {r.stderr.strip()[:500]}")
        info = {
            **key_info,
            **codegen_tuple(),
            "entry": ENTRY,
            "compiler": cc,
            "built_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "build_s": round(time.perf_counter() - t0, 2),
        }
        meta = tmpd / "lib.json"
        meta.write_text(json.dumps(info, indent=1))
        os.replace(meta, target.with_suffix(".json"))
        os.replace(so, target)  # last: the library's presence means complete
    return info
