"""Native backend of the code generator: the same expression DAG as C, as a CPython extension.

The Python backend (:func:`.expr.generate_source`) costs about 20 ns per expression node,
so a law of a few hundred nodes stays tens of bare calls above the call floor. Here the
same straight-line program is emitted as C and compiled into an extension module with one
``METH_FASTCALL`` function taking the same argument groups (tuples of floats) and
returning the same tuple. Bitwise equal to the Python backend by construction: IEEE double
``+ - * /``, the same libm functions Python's ``math`` calls, ``-ffp-contract=off`` so no
fused multiply-add changes a rounding, no ``-ffast-math``.

Differences kept explicit: Python raises at the operation (``ZeroDivisionError``, math
domain ``ValueError``); C computes an inf or NaN and the function raises ``ValueError``
after the program when an output is not finite. A barrier check raises the same
:class:`~.errors.BarrierCrossedError` at the same point of the program.

The module is built with the C compiler the workspace build needs anyway (``$CC`` or
``cc``), into the derivation cache (:func:`.laws.cache_dir`, subdirectory ``native``) under the
hash of its source, so each law is compiled once per machine.
"""

from __future__ import annotations

import hashlib
import importlib.machinery
import importlib.util
import math
import os
import shutil
import subprocess
import sysconfig
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from .errors import ConfigError
from .expr import INFIX, BarrierCheck, Graph, _barrier

_C_FUNCS = {"sin": "sin", "cos": "cos", "tan": "tan", "exp": "exp", "log": "log", "sqrt": "sqrt",
            "tanh": "tanh", "atan": "atan", "abs": "fabs", "sign": "sccdc_sign"}


def _cache_dir() -> Path:
    from .laws import cache_dir  # laws imports this module lazily; no cycle

    return cache_dir() / "native"


def generate_c(graph: Graph, outputs: Sequence[int], arg_groups: Sequence[Sequence[str]], module: str,
               checks: Sequence[BarrierCheck] = ()) -> str:
    """C source of an extension module ``module`` whose function ``f`` evaluates ``outputs``."""
    known = {name for group in arg_groups for name in group}
    missing = graph.free_vars(outputs) - known
    if missing:
        raise ValueError(f"expressions depend on unbound variables {sorted(missing)}")
    slot = {name: f"a{j}_{k}" for j, group in enumerate(arg_groups) for k, name in enumerate(group)}
    body: list[str] = []
    for j, group in enumerate(arg_groups):
        body.append(f"    if (!PyTuple_Check(args[{j}]) || PyTuple_GET_SIZE(args[{j}]) != {len(group)}) "
                    f"return bad_arg({j}, {len(group)});")
        for k, name in enumerate(group):
            body.append(f"    const double {slot[name]} = as_double(PyTuple_GET_ITEM(args[{j}], {k}));")
        if group:
            body.append("    if (PyErr_Occurred()) return NULL;")
    check_at = {c.node: c for c in checks}
    expr_of: dict[int, str] = {}
    for nid in graph._topo(list(outputs) + [c.node for c in checks]):
        node = graph.nodes[nid]
        if node.op == "var":
            expr_of[nid] = slot[node.name]
        elif node.op == "const":
            v = node.value
            expr_of[nid] = ("NAN" if math.isnan(v) else ("INFINITY" if v > 0 else "(-INFINITY)")
                            if math.isinf(v) else f"({v!r})")
        else:
            a = [expr_of[i] for i in node.args]
            if node.op in INFIX:
                rhs = f"{a[0]} {INFIX[node.op]} {a[1]}"
            elif node.op == "powc":
                rhs = f"{a[0]} * {a[0]}" if node.value == 2.0 else f"pow({a[0]}, {node.value!r})"
            else:
                rhs = f"{_C_FUNCS[node.op]}({a[0]})"
            body.append(f"    const double t{nid} = {rhs};")
            expr_of[nid] = f"t{nid}"
        check = check_at.get(nid)
        if check is not None:
            limit = slot[check.limit]
            # `!(|z| < L)` also catches NaN, which must never reach 1/(L^2 - z^2)
            body.append(f"    if (!(fabs({expr_of[nid]}) < {limit})) "
                        f"return barrier({check.index}, {expr_of[nid]}, {limit});")
    outs = [expr_of[o] for o in outputs]
    body.append("    if (!(" + " && ".join(f"isfinite({o})" for o in outs) + ")) return not_finite();")
    body.append(f"    PyObject *r = PyTuple_New({len(outs)});")
    body.append("    if (r == NULL) return NULL;")
    for k, o in enumerate(outs):
        body.append(f"    PyTuple_SET_ITEM(r, {k}, PyFloat_FromDouble({o}));")
    body.append("    return r;")
    n_args = len(arg_groups)
    return f"""#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>

static PyObject *barrier_factory = NULL;

static double sccdc_sign(double v) {{ return (double)((v > 0.0) - (v < 0.0)); }}

/* exact floats (the common case) without the general conversion's call */
static inline double as_double(PyObject *o) {{
    return PyFloat_CheckExact(o) ? PyFloat_AS_DOUBLE(o) : PyFloat_AsDouble(o);
}}

static PyObject *bad_arg(int j, int n) {{
    PyErr_Format(PyExc_TypeError, "argument %d must be a tuple of %d floats", j, n);
    return NULL;
}}

static PyObject *barrier(int index, double z, double limit) {{
    PyObject *exc = PyObject_CallFunction(barrier_factory, "idd", index, z, limit);
    if (exc != NULL) {{
        PyErr_SetObject((PyObject *)Py_TYPE(exc), exc);
        Py_DECREF(exc);
    }}
    return NULL;
}}

static PyObject *not_finite(void) {{
    PyErr_SetString(PyExc_ValueError,
                    "non-finite result (a division by zero or a math domain error in the law)");
    return NULL;
}}

static PyObject *f(PyObject *self, PyObject *const *args, Py_ssize_t nargs) {{
    if (nargs != {n_args}) {{
        PyErr_Format(PyExc_TypeError, "expected {n_args} arguments, got %zd", nargs);
        return NULL;
    }}
{chr(10).join(body)}
}}

static PyObject *set_barrier(PyObject *self, PyObject *fn) {{
    Py_XINCREF(fn);
    Py_XSETREF(barrier_factory, fn);
    Py_RETURN_NONE;
}}

static PyMethodDef methods[] = {{
    {{"f", (PyCFunction)(void (*)(void))f, METH_FASTCALL, "the generated function"}},
    {{"set_barrier", set_barrier, METH_O, "the factory of barrier-crossed errors"}},
    {{NULL, NULL, 0, NULL}}
}};

static struct PyModuleDef mod = {{PyModuleDef_HEAD_INIT, "{module}", NULL, -1, methods}};

PyMODINIT_FUNC PyInit_{module}(void) {{ return PyModule_Create(&mod); }}
"""


def compiler() -> str:
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if not cc:
        raise ConfigError("controller.backend = 'native' needs a C compiler (cc or $CC); none found. "
                          "Install gcc or set controller.backend: python")
    return cc


def compile_native(graph: Graph, outputs: Sequence[int], arg_groups: Sequence[Sequence[str]], *,
                   name: str = "f", checks: Sequence[BarrierCheck] = ()) -> Callable[..., tuple[float, ...]]:
    """The function :func:`.expr.compile_function` would give, as compiled C (cached on disk)."""
    probe = generate_c(graph, outputs, arg_groups, "MODULE", checks)
    digest = hashlib.sha256(probe.encode()).hexdigest()[:24]
    module = f"_sccdc_{name}_{digest}"
    src = probe.replace("MODULE", module)
    out_dir = _cache_dir()
    so = out_dir / f"{module}{sysconfig.get_config_var('EXT_SUFFIX')}"
    if not so.exists():
        out_dir.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(dir=out_dir) as tmp:
            c_file = Path(tmp) / f"{module}.c"
            c_file.write_text(src, encoding="utf-8")
            tmp_so = Path(tmp) / so.name
            cmd = [compiler(), "-O2", "-ffp-contract=off", "-fno-fast-math", "-shared", "-fPIC",
                   f"-I{sysconfig.get_paths()['include']}", str(c_file), "-o", str(tmp_so), "-lm"]
            proc = subprocess.run(cmd, capture_output=True, text=True, check=False)  # noqa: S603
            if proc.returncode != 0:
                raise RuntimeError(f"compiling the native {name} failed ({' '.join(cmd)}):\n{proc.stderr[-2000:]}")
            os.replace(tmp_so, so)  # atomic: a parallel build of the same law is harmless
    loader = importlib.machinery.ExtensionFileLoader(module, str(so))
    spec = importlib.util.spec_from_file_location(module, str(so), loader=loader)
    assert spec is not None
    mod: Any = importlib.util.module_from_spec(spec)
    loader.exec_module(mod)
    mod.set_barrier(_barrier)
    fn: Callable[..., tuple[float, ...]] = mod.f
    return fn
