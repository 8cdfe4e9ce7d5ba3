"""Telemetry messages defined once, as data, and every encoder derived from the definitions.

A `Message` is a pymavlink message class and, for each field of its constructor in order, an
expression over the vehicle's state: a record column by its lower-case name (`phi`, `c_psi`, `u_t`,
`w_1`, … from `core/record.py`), a vehicle constant (declared with the table: `thrust_max`,
`origin_lat`, …, each a Python expression over the vehicle's `Telemetry`), the time (`t_ms`,
`t_us32`: wrapped to 32 bits, `t_us`), a named value of the table or a literal, combined with
`+ - * / // %`, tuples and the functions of `FUNCTIONS` (plus any the table adds). A key may name
several consecutive fields that one tuple-valued expression fills (`("q1", "q2", "q3", "q4")`);
extension fields left out take the constructor's defaults.

`Encoders(table)` generates, from that text and like mavgen, one Python module (written once per
distinct table to a cache folder, so numba caches its machine code):
- per message, the scalar encoder: the constructor's fields from the vehicle's row
  (`Encoders.fields`, `Encoders.build`: the pymavlink object). It is the reference, the path of
  every value the compiled one cannot vouch for, and what `Telemetry.build` returns;
- `frames`, one compiled pass that writes the MAVLink 2 frames of the due messages of one vehicle or
  of many (each sender its own sequence number), every payload from the same expressions compiled
  with numba (the same libm calls in the same order, the same float32 rounding, round half to even).
  Messages whose expressions use a function without a compiled twin (`hypot`, `atan2`), and messages
  not in the table, come in as payloads packed in Python. A vehicle for which a compiled message reads
  a non-finite value or produces one its field cannot hold is handed back (`handover`) and framed from
  the scalar encoders, which raise or pack exactly as pymavlink does.

So an edit of a definition changes every link, signed or not, and every path that reaches it.
"""

from __future__ import annotations

import ast
import hashlib
import importlib.util
import inspect
import math
import os
import struct
import sys
import tempfile
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from numba import njit

from quadsitl.core import record as rec
from quadsitl.mavlink import batchpack
from quadsitl.core.attitude import quat_from_euler, quat_from_euler_compiled

TIMES = ("t_ms", "t_us32", "t_us")
PAYLOAD_MAX = 255


@njit(cache=True, inline="always")
def c_round(x):
    """round(x) as an integral float: half to even, as Python's."""
    return np.rint(x)


@njit(cache=True, inline="always")
def c_max(a, b):
    """Python's max(a, b): the first argument unless the second is greater."""
    return b if b > a else a


@njit(cache=True, inline="always")
def c_min(a, b):
    return b if b < a else a


@njit(cache=True, inline="always")
def c_remainder(x, y):
    """math.remainder(x, y) for finite x and finite y > 0, as CPython computes it."""
    absx = abs(x)
    m = np.fmod(absx, y)
    c = y - m
    if m < c:
        r = m
    elif m > c:
        r = -c
    else:  # half way: the even quotient
        r = m - 2.0 * np.fmod(0.5 * (absx - m), y)
    return math.copysign(1.0, x) * r


@njit(cache=True, inline="always")
def c_degrees(x):
    return math.degrees(x)  # numba multiplies by 180 / π, the constant CPython multiplies by


_DBL_MIN = 2.2250738585072014e-308
# CPython 3.12 on rescales subnormal arguments to hypot by 1 / DBL_MIN and runs its usual algorithm;
# 3.10 and 3.11 divide them by the largest and take a plain compensated sum. Which one runs here:
_HYPOT_RESCALES_SUBNORMALS = math.hypot(1.86929442430192e-309, 1.06626791e-315) != 1.869294424302223e-309


@njit(cache=True, inline="always")
def _dl_mul(x, y):
    """x·y as an exact double-length (hi, lo): Veltkamp splitting and Dekker's product (the same
    exact pair as CPython's fma-based dl_mul)."""
    t = x * 134217729.0  # 2 ** 27 + 1
    xh = t - (t - x)
    xl = x - xh
    t = y * 134217729.0
    yh = t - (t - y)
    yl = y - yh
    p = xh * yh
    q = xh * yl + xl * yh
    z = p + q
    return z, p - z + q + xl * yl


@njit(cache=True)
def c_hypot(x, y):
    """math.hypot(x, y) as CPython (3.10 on) computes it (mathmodule.c
    vector_norm): lossless scaling by a power of two and squaring, a compensated sum from 1.0, the
    square root and one differential correction."""
    if math.isinf(x) or math.isinf(y):
        return math.inf
    if math.isnan(x) or math.isnan(y):
        return math.nan
    vec = (abs(x), abs(y))
    top = max(vec[0], vec[1])
    if top == 0.0:
        return top
    unscale = 1.0
    _, e = math.frexp(top)
    if e < -1023 and not _HYPOT_RESCALES_SUBNORMALS:
        csum, frac = 1.0, 0.0
        for v in vec:
            v = (v / top) * (v / top)
            s = csum + v
            frac += (csum - s) + v
            csum = s
        return top * math.sqrt(csum - 1.0 + frac)
    if e < -1023:  # subnormal: ldexp(1.0, -e) would overflow
        vec = (vec[0] / _DBL_MIN, vec[1] / _DBL_MIN)
        _, e = math.frexp(top / _DBL_MIN)
        unscale = _DBL_MIN
    scale = math.ldexp(1.0, -e)
    csum, frac1, frac2 = 1.0, 0.0, 0.0
    for v in vec:
        hi, lo = _dl_mul(v * scale, v * scale)
        s = csum + hi
        frac2 += (csum - s) + hi
        csum = s
        frac1 += lo
    h = math.sqrt(csum - 1.0 + (frac1 + frac2))
    hi, lo = _dl_mul(-h, h)
    s = csum + hi
    frac2 += (csum - s) + hi
    csum = s
    frac1 += lo
    h += (csum - 1.0 + (frac1 + frac2)) / (2.0 * h)
    return unscale * (h / scale)


@njit(cache=True, inline="always")
def c_atan2(y, x):
    """math.atan2 for finite y and x: both are the C library's atan2 there (CPython's own cases are
    the zeros, where C99's atan2 gives the same)."""
    return math.atan2(y, x)


# name → (the Python function, its compiled twin giving the same bits for finite arguments, or None)
FUNCTIONS = {
    "round": (round, c_round),
    "min": (min, c_min),
    "max": (max, c_max),
    "degrees": (math.degrees, c_degrees),
    "remainder": (math.remainder, c_remainder),
    "quat": (quat_from_euler, quat_from_euler_compiled),
    "hypot": (math.hypot, c_hypot),  # CPython's own algorithm, not the C library's
    "atan2": (math.atan2, c_atan2),
}

_ALLOWED = (ast.Expression, ast.BinOp, ast.UnaryOp, ast.Call, ast.Name, ast.Constant, ast.Tuple, ast.Load,
            ast.Add, ast.Sub, ast.Mult, ast.Div, ast.FloorDiv, ast.Mod, ast.USub, ast.UAdd)
_SIZES = {"b": 1, "B": 1, "h": 2, "H": 2, "i": 4, "I": 4, "q": 8, "Q": 8, "f": 4, "d": 8}


@dataclass(frozen=True)
class Message:
    """One message: its pymavlink class, and its constructor's fields as expressions (in order)."""

    cls: type
    fields: dict = field(compare=False)

    @property
    def id(self) -> int:
        return self.cls.id

    def with_fields(self, **changes: str) -> Message:
        """The same message with some fields defined anew (by their names)."""
        unknown = set(changes) - {n for key in self.fields for n in ((key,) if isinstance(key, str) else key)}
        if unknown:
            raise ValueError(f"{self.cls.msgname} has no field {sorted(unknown)} defined here")
        return replace(self, fields={k: changes.get(k, v) if isinstance(k, str) else v
                                     for k, v in self.fields.items()})


@dataclass(frozen=True)
class Table:
    """The message definitions and what their expressions may name besides the record columns:
    vehicle constants (name → Python expression over `tel`, the vehicle's Telemetry), named values,
    derived quantities (name → expression, usable in any field) and functions (name → (Python
    function, compiled twin or None); module-level functions, so the generated code can import them)."""

    messages: tuple[Message, ...]
    constants: dict = field(default_factory=dict, compare=False)
    values: dict = field(default_factory=dict, compare=False)
    derived: dict = field(default_factory=dict, compare=False)
    functions: dict = field(default_factory=dict, compare=False)

    def replace_message(self, message: Message) -> Table:
        """This table with the definition of message.id replaced (the way to edit one message)."""
        if message.id not in {m.id for m in self.messages}:
            raise ValueError(f"{message.cls.msgname} is not in the table")
        return replace(self, messages=tuple(message if m.id == message.id else m for m in self.messages))

    def message(self, msg_id: int) -> Message:
        return next(m for m in self.messages if m.id == msg_id)


class _Rewrite(ast.NodeTransformer):
    """An expression of the table as Python over w (the row), k (the constants) and the times."""

    def __init__(self, table: Table, compiled: bool) -> None:
        self.table, self.compiled = table, compiled
        self.columns = {name.lower(): i for name, i in rec.LAYOUT.index.items()}
        self.constant_index = {name: i for i, name in enumerate(table.constants)}
        self.functions = {**FUNCTIONS, **table.functions}
        self.reads_w: set[int] = set()
        self.reads_k: set[int] = set()
        self.python_only = False
        self._expanding: list[str] = []

    def expression(self, text: str) -> str:
        tree = ast.parse(text, mode="eval")
        for node in ast.walk(tree):
            if not isinstance(node, _ALLOWED):
                raise ValueError(f"{text!r}: {type(node).__name__} is not allowed in a message definition")
        return ast.unparse(self.visit(tree).body)

    def visit_Call(self, node: ast.Call) -> ast.AST:
        if not isinstance(node.func, ast.Name) or node.func.id not in self.functions or node.keywords:
            raise ValueError(f"{ast.unparse(node)}: unknown function (known: {sorted(self.functions)})")
        py, twin = self.functions[node.func.id]
        self.python_only |= twin is None
        node.args = [self.visit(a) for a in node.args]
        node.func = ast.Name(f"{'c' if self.compiled else 'p'}_{node.func.id}", ast.Load())
        return node

    def visit_Name(self, node: ast.Name) -> ast.AST:
        name = node.id
        if name in self.table.derived:
            if name in self._expanding:
                raise ValueError(f"derived quantity {name} refers to itself")
            self._expanding.append(name)
            tree = self.visit(ast.parse(self.table.derived[name], mode="eval")).body
            self._expanding.pop()
            return tree
        if name in self.columns:
            self.reads_w.add(self.columns[name])
            return ast.Subscript(ast.Name("w", ast.Load()), ast.Constant(self.columns[name]), ast.Load())
        if name in self.constant_index:
            self.reads_k.add(self.constant_index[name])
            return ast.Subscript(ast.Name("k", ast.Load()), ast.Constant(self.constant_index[name]), ast.Load())
        if name in TIMES:
            return node
        if name in self.table.values:
            return ast.Constant(self.table.values[name])
        raise ValueError(f"{name} is not a record column, a vehicle constant, a time or a named value")


def _wire(cls) -> list[tuple[str, str, int, int]]:
    """(field name, struct code, array length (0: scalar), byte offset) in wire order."""
    codes = cls.native_format.decode()[1:] if isinstance(cls.native_format, (bytes, bytearray)) else cls.native_format[1:]
    out, pos = [], 0
    for name, code, n in zip(cls.ordered_fieldnames, codes, cls.array_lengths):
        out.append((name, code, n, pos))
        pos += _SIZES.get(code, 1) * max(n, 1)
    if pos != cls.unpacker.size:
        raise ValueError(f"{cls.msgname}: cannot lay out its fields")
    return out


def _put(code: str, pos: int, value: str) -> str:
    if code == "f":
        return f"put_f32(buf, {pos}, {value})"
    if code == "d":
        return f"put_f64(buf, {pos}, {value})"
    n = _SIZES[code]
    if code.isupper():
        lo, hi = 0, 2 ** (8 * n) - 1
    else:
        lo, hi = -(2 ** (8 * n - 1)), 2 ** (8 * n - 1) - 1
    hi = min(hi, 2 ** 62)  # beyond that the Python path judges
    lo = max(lo, -(2 ** 62))
    return f"put_int(buf, {pos}, float({value}), {n}, {float(lo)!r}, {float(hi)!r})"


class _Generated:
    def __init__(self, table: Table) -> None:
        self.lines: list[str] = []
        self.compiled: list[int] = []
        self.table = table

    def emit(self, *lines: str) -> None:
        self.lines.extend(lines)

    def message(self, m: Message) -> None:
        cls = m.cls
        names: list[str] = []
        exprs: list[tuple[tuple[str, ...], str]] = []
        for key, text in m.fields.items():
            key = (key,) if isinstance(key, str) else tuple(key)
            names.extend(key)
            exprs.append((key, text))
        if names != list(cls.fieldnames[: len(names)]):
            raise ValueError(f"{cls.msgname}: fields {names} are not the constructor's {list(cls.fieldnames)} in order")
        params = list(inspect.signature(cls.__init__).parameters.values())[1:]
        for p in params[len(names):]:
            if p.default is p.empty:
                raise ValueError(f"{cls.msgname}: field {p.name} has no default and no definition")
            exprs.append(((p.name,), repr(tuple(p.default) if isinstance(p.default, list) else p.default)))
        access: dict[str, str] = {}
        for variant in ("p", "c"):
            rewrite = _Rewrite(self.table, compiled=variant == "c")
            body = []
            for j, (key, text) in enumerate(exprs):
                body.append(f"    v{j} = {rewrite.expression(text)}")
                for e, name in enumerate(key):
                    access[name] = f"v{j}" if len(key) == 1 else f"v{j}[{e}]"
            if variant == "p":
                ret = ", ".join(access[n] for n in cls.fieldnames)
                self.emit(f"def fields_{m.id}(w, k, t_ms, t_us32, t_us):",
                          f'    """{cls.msgname}: the constructor\'s fields."""', *body,
                          f"    return ({ret},)", "", "")
                continue
            if rewrite.python_only or any(code in "cs" for _, code, _, _ in _wire(cls)):
                return  # packed in Python, framed compiled
            checks = [f"w[{c}]" for c in sorted(rewrite.reads_w)] + [f"k[{c}]" for c in sorted(rewrite.reads_k)]
            puts = []
            for name, code, n, pos in _wire(cls):
                if n:
                    puts += [f"    ok &= {_put(code, pos + _SIZES[code] * e, f'{access[name]}[{e}]')}"
                             for e in range(n)]
                else:
                    puts.append(f"    ok &= {_put(code, pos, access[name])}")
            self.emit("@njit(cache=True, error_model='numpy')",
                      f"def payload_{m.id}(w, k, t_ms, t_us32, t_us, buf):",
                      f'    """{cls.msgname} into buf: its size, or -1 where the Python path must judge."""')
            if checks:
                self.emit(f"    if not ({' and '.join(f'math.isfinite({c})' for c in checks)}):",
                          "        return -1")
            self.emit(*body, "    ok = True", *puts, f"    return {cls.unpacker.size} if ok else -1", "", "")
            self.compiled.append(m.id)

    def framer(self) -> None:
        self.emit("@njit(cache=True, error_model='numpy')",
                  "def frames(ws, consts, t, msgs, vehicles, compid, pre, pre_sizes, out, ends):",
                  '    """See messages.Encoders.frames."""',
                  "    t_ms = np.int64(np.rint(t * 1e3)) & 0xFFFFFFFF  # as messages.times(t)",
                  "    t_us = np.int64(np.rint(t * 1e6))",
                  "    t_us32 = t_us & 0xFFFFFFFF",
                  "    buf = np.zeros(PAYLOAD_MAX, np.uint8)",
                  "    pos = 0",
                  "    nf = 0",
                  "    nh = 0",
                  "    for v in range(vehicles.shape[1]):",
                  "        w = ws[vehicles[0, v]]",
                  "        k = consts[vehicles[0, v]]",
                  "        sysid = vehicles[1, v]",
                  "        seq = vehicles[2, v]",
                  "        pos0, nf0 = pos, nf",
                  "        vehicles[3, v] = 0",
                  "        for j in range(msgs.shape[1]):",
                  "            mid = msgs[0, j]",
                  "            size = -2  # packed in Python by the caller")
        for n, mid in enumerate(self.compiled):
            self.emit(f"            {'if' if n == 0 else 'elif'} mid == {mid} and msgs[2, j] == 0:",
                      f"                size = payload_{mid}(w, k, t_ms, t_us32, t_us, buf)")
        self.emit("            if size == -2:",
                  "                size = pre_sizes[v, j]",
                  "                if size < 0:",
                  "                    continue  # refused by the Python packer (the caller counts it)",
                  "                for b in range(size):",
                  "                    buf[b] = pre[v, j, b]",
                  "            if size < 0:",
                  "                vehicles[3, v] = 1",
                  "                break",
                  "            pos = write_frame(out, pos, buf, size, seq, sysid, compid, mid, msgs[1, j])",
                  "            ends[nf] = pos",
                  "            nf += 1",
                  "            seq = (seq + 1) & 0xFF",
                  "        if vehicles[3, v]:",
                  "            pos, nf = pos0, nf0",
                  "            nh += 1",
                  "        else:",
                  "            vehicles[2, v] = seq",
                  "    return pos, nf, nh",
                  "")

    def constants(self) -> None:
        values = ", ".join(self.table.constants.values())
        self.emit("def constants(tel):", '    """The vehicle constants, in the table\'s order."""',
                  f"    return ({values}{',' if values else ''})", "", "")


def _header(table: Table) -> list[str]:
    lines = ["# Generated by quadsitl.autopilot.messages from the telemetry's message definitions: do not edit.",
             "import math", "import numpy as np", "from numba import njit",
             "from quadsitl.mavlink.batchpack import put_f32, put_f64, put_int, write_frame",
             f"PAYLOAD_MAX = {PAYLOAD_MAX}"]
    for name, (py, twin) in {**FUNCTIONS, **table.functions}.items():
        for prefix, fn in (("p", py), ("c", twin)):
            if fn is None:
                continue
            if getattr(fn, "__module__", None) == "builtins":
                lines.append(f"{prefix}_{name} = {fn.__name__}")
            else:
                lines.append(f"from {fn.__module__} import {_name_in_module(fn)} as {prefix}_{name}")
    return lines + ["", ""]


def _name_in_module(fn) -> str:
    """The name a module-level function (or compiled function) has in its module."""
    for name, obj in vars(sys.modules[fn.__module__]).items():
        if obj is fn:
            return name
    raise ValueError(f"{fn!r} is not a module-level function: the generated code cannot import it")


def _source_of(table: Table) -> str:
    gen = _Generated(table)
    gen.emit(*_header(table))
    for m in table.messages:
        gen.message(m)
    gen.constants()
    gen.framer()
    gen.emit(f"COMPILED = {tuple(gen.compiled)!r}")
    return "\n".join(gen.lines) + "\n"


def _cache_dir() -> Path:
    here = Path(__file__).with_name("__pycache__") / "generated"
    for folder in (here, Path(tempfile.gettempdir()) / f"quadsitl-generated-{os.getuid()}"):
        try:
            folder.mkdir(parents=True, exist_ok=True)
            if os.access(folder, os.W_OK):
                return folder
        except OSError:
            continue
    raise OSError("no writable folder for the generated telemetry encoders")


def _load(source: str, helpers: list[str]) -> object:
    """The module of this source, written once under a name that changes with it and with the
    sources it calls into (so numba's cache, keyed by file, never runs stale machine code)."""
    digest = hashlib.sha256("\0".join([source, *helpers]).encode()).hexdigest()[:20]
    name = f"quadsitl_telemetry_{digest}"
    if name in sys.modules:
        return sys.modules[name]
    path = _cache_dir() / f"{name}.py"
    if not path.exists() or path.read_text() != source:
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(source)
        os.replace(tmp, path)
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def _times(t: float) -> tuple[int, int, int]:
    us = int(round(t * 1e6))
    return int(round(t * 1e3)) & 0xFFFFFFFF, us & 0xFFFFFFFF, us


class Encoders:
    """Everything derived from one Table: scalar fields and builders per message, the vehicle
    constants, and the compiled framer."""

    def __init__(self, table: Table) -> None:
        source = _source_of(table)
        modules = {sys.modules[__name__], batchpack,
                   sys.modules[quat_from_euler.__module__]}
        for py, twin in table.functions.values():
            for fn in (py, twin):
                if fn is not None and getattr(fn, "__module__", "builtins") != "builtins":
                    modules.add(sys.modules[fn.__module__])
        self.module = _load(source, sorted(inspect.getsource(m) for m in modules))
        self.table = table
        self.source = source
        self.classes = {m.id: m.cls for m in table.messages}
        self.ids = frozenset(self.classes)
        self.compiled = frozenset(self.module.COMPILED)
        self.reads_constants = frozenset(m.id for m in table.messages if self._reads_constants(m))
        self.n_constants = max(1, len(table.constants))
        self._fields = {mid: getattr(self.module, f"fields_{mid}") for mid in self.ids}
        # frames(ws, consts, t, msgs, vehicles, compid, pre, pre_sizes, out, ends) → (bytes, frames,
        # vehicles handed back): the frames of the messages msgs[0] (crc_extras msgs[1]) for each
        # vehicle v, whose row is ws[vehicles[0, v]] and constants consts[vehicles[0, v]], from system
        # id vehicles[1, v] with sequence numbers from vehicles[2, v] on (advanced in place), into out,
        # each frame's end offset in ends. pre[v, j, :pre_sizes[v, j]]: the payload of a message
        # packed in Python (size −1: refused, skipped): one not in COMPILED, or one msgs[2, j] marks.
        # vehicles[3, v] is set to 1 for a vehicle handed back (none of its frames written, its
        # sequence number untouched).
        self.frames = self.module.frames

    def _reads_constants(self, m: Message) -> bool:
        rewrite = _Rewrite(self.table, compiled=False)
        for text in m.fields.values():
            rewrite.expression(text)
        return bool(rewrite.reads_k)

    def constants(self, tel) -> tuple:
        """The vehicle constants of one vehicle (its Telemetry), in the table's order."""
        return self.module.constants(tel) or (0.0,)

    def fields(self, tel, msg_id: int, t: float) -> tuple:
        """msg_id's constructor fields for this vehicle at t (scalar, Python floats and ints)."""
        return self._fields[msg_id](tel.v.reported_row.tolist(), self.constants(tel), *_times(t))

    def build(self, tel, msg_id: int, t: float):
        """msg_id as a pymavlink message (raises what pymavlink raises for a value it cannot carry
        only when packed)."""
        return self.classes[msg_id](*self.fields(tel, msg_id, t))

    def warm_up(self) -> None:
        """Compile (or load from numba's cache) the framer with the argument types the streamer
        passes."""
        ids = sorted(self.compiled) or [0]
        msgs = np.array([ids, [0] * len(ids), [0] * len(ids)], np.int64)
        out = np.zeros(len(ids) * (12 + PAYLOAD_MAX), np.uint8)
        self.frames(np.zeros((1, rec.WIDTH)), np.zeros((1, self.n_constants)), 0.0, msgs,
                    np.array([[0], [1], [0], [0]], np.int64), 1, np.zeros((1, len(ids), 1), np.uint8),
                    np.full((1, len(ids)), -1, np.int64), out, np.zeros(len(ids), np.int64))


_encoders: dict[str, Encoders] = {}
_by_identity: dict[int, tuple[Table, Encoders]] = {}


def encoders(table: Table) -> Encoders:
    """The Encoders of a table, generated once per process and distinct table."""
    found = _by_identity.get(id(table))
    if found is not None and found[0] is table:
        return found[1]
    key = _source_of(table)
    enc = _encoders.get(key)
    if enc is None:
        enc = _encoders[key] = Encoders(table)
    _by_identity[id(table)] = (table, enc)
    return enc


def times(t: float) -> tuple[int, int, int]:
    """(t_ms, t_us32, t_us) of simulated time t, as the messages carry them."""
    return _times(t)


__all__ = ["Message", "Table", "Encoders", "encoders", "times", "FUNCTIONS", "TIMES"]
