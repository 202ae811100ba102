"""Fuzzing of the stroke/shot JSON, InkML and SVG readers (and what a read file feeds).

Run: ``python bench/fuzz_readers.py [--cases N] [--seed S] [--budget SECONDS] [--shallow]``.
Prints counts per outcome and the slowest case; exits 1 if any case crashed (an
exception that is not a :class:`~space_time_sketch.stc_core.errors.StcError`), hung
past the per-case budget, or produced a non-finite DLOA. Asserts nothing else.

Inputs:

- *mutations* of real files: the bundled strokes in ``stc_core/data/strokes`` and a few
  Omniglot drawings converted to ``stc-stroke`` JSON and InkML; each case applies 1-3 of
  byte flips, truncation, duplication or deletion of a chunk, number replacement (by
  ``1e309``, ``NaN``, ``-0``, ``1e-320``, huge integers...; or plausible perturbed values)
- *generated* documents (hypothesis): near-valid JSON stroke/shot trees, InkML traces and
  SVG path data made of random tokens.

A case passes when it reads, or is refused with an ``StcError``. "Deep" cases (default)
also evaluate what was read: a JSON shot through ``prepare_shot`` + ``evaluate_shot``,
each InkML/SVG stroke through ``synthesise``; every DLOA (and twist) on a small grid
must be finite.

``tests/core/test_fuzz_readers.py`` loads this file and runs a few hundred cases.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import random
import re
import signal
import sys
import time
import warnings
from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from types import FrameType

import numpy as np
from space_time_sketch.stc_core.dloa.classify import synthesise
from space_time_sketch.stc_core.dloa.surface import Dloa
from space_time_sketch.stc_core.errors import StcError
from space_time_sketch.stc_core.io._common import package_data_path
from space_time_sketch.stc_core.io.inkml import loads_inkml
from space_time_sketch.stc_core.io.shot_json import loads_shot_json
from space_time_sketch.stc_core.io.stroke_json import loads_stroke_json
from space_time_sketch.stc_core.io.svg import loads_svg
from space_time_sketch.stc_core.shot.model import Shot
from space_time_sketch.stc_core.solve import evaluate_shot, prepare_shot
from space_time_sketch.stc_core.strokes.record import StrokeFile

#: Outcomes that mean the tool misbehaved.
BAD_PREFIXES = ("crash:", "timeout", "nonfinite")
#: Replacement numbers: overflow, NaN spelt out, signed zero, subnormal, huge integers...
NUMBERS = (
    "1e309",
    "-1e309",
    "1e300",
    "-1e300",
    "NaN",
    "Infinity",
    "-Infinity",
    "nan",
    "inf",
    "-0",
    "0",
    "1e-320",
    "5e-324",
    "-1",
    "2",
    "0.5",
    "1",
    "-2147483649",
    "9" * 40,
    "9" * 400,
    "1.7976931348623157e308",
    "4294967296",
    "1e",
    ".5",
    "-",
    "0x10",
    "1_000",
    "true",
    "null",
    '"7"',
    "[]",
    "{}",
)
SYNTAX = (
    b"[",
    b"]",
    b"{",
    b"}",
    b",",
    b":",
    b'"',
    b"<",
    b">",
    b"/",
    b"&",
    b";",
    b"\x00",
    b"<!DOCTYPE x [<!ENTITY a 'b'>]>",
    b"&amp;",
    b"&#0;",
    b"\xff\xfe",
    b"\xef\xbb\xbf",
    b" M ",
    b" z ",
    b"e",
    b"-",
    b"!",
    b"'",
    b"?",
    b"*",
)
_NUMBER_RE = re.compile(rb"-?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?")


@dataclass
class Tally:
    """Counts per outcome, the bad cases and the slowest case."""

    counts: Counter[str] = field(default_factory=Counter)
    bad: list[tuple[str, str, bytes]] = field(default_factory=list)
    slowest: tuple[float, str, str] = (0.0, "", "")

    def add(self, name: str, outcome: str, seconds: float, data: bytes) -> None:
        self.counts[outcome] += 1
        if outcome.startswith(BAD_PREFIXES):
            self.bad.append((name, outcome, data))
        if seconds > self.slowest[0]:
            self.slowest = (seconds, name, outcome)

    @property
    def total(self) -> int:
        return sum(self.counts.values())


class _Timeout(BaseException):
    """Raised by the alarm: a BaseException so no reader's ``except Exception`` eats it."""


def _alarm(signum: int, frame: FrameType | None) -> None:
    raise _Timeout


def check_dloa(dloa: Dloa, what: str) -> None:
    """Evaluate a DLOA on a small grid; raise if anything is non-finite."""
    pts = dloa.evaluate(np.linspace(0.0, 1.0, 17), np.linspace(0.0, 1.0, 9))
    if not np.all(np.isfinite(pts)):
        raise FloatingPointError(f"{what}: non-finite DLOA")


def check_shot(shot: Shot) -> None:
    """Evaluate a read shot the way the pipeline does; raise if anything is non-finite."""
    prepared = prepare_shot(shot, body_length=1.0)
    evaluated = evaluate_shot(prepared)
    s = np.linspace(0.0, 1.0, 17)
    t = np.linspace(0.0, 1.0, 9)
    for name, dloa in evaluated.dloas.items():
        pts = dloa.evaluate(s, t)
        tw = evaluated.twist[name].evaluate(s, t)
        if not (np.all(np.isfinite(pts)) and np.all(np.isfinite(tw))):
            raise FloatingPointError(f"line {name!r}: non-finite DLOA or twist")


def read_case(suffix: str, data: bytes, deep: bool = True) -> str:
    """Read *data* as a file of type *suffix*; the name of what happened ("ok", an error...)."""
    if suffix == ".json":
        shot = loads_shot_json(data, "fuzz.json")
        with contextlib.suppress(StcError):  # a shot file is not a stroke file: fine
            loads_stroke_json(data, "fuzz.json")
        if deep:
            check_shot(shot)
    else:
        reader = loads_inkml if suffix == ".inkml" else loads_svg
        sf: StrokeFile = reader(data, "fuzz" + suffix)
        if deep:  # 2D drawings hold any number of strokes: build each one's DLOA
            for rec in sf.strokes:
                check_dloa(synthesise(rec.stroke, b=0.3)[0], rec.stroke.label)
    return "ok"


def run_case(suffix: str, data: bytes, budget: float, deep: bool = True) -> tuple[str, float]:
    """(outcome, seconds) of one case under a wall-clock budget (SIGALRM, main thread only)."""
    old = signal.signal(signal.SIGALRM, _alarm)
    signal.setitimer(signal.ITIMER_REAL, budget)
    t0 = time.perf_counter()
    caught: list[warnings.WarningMessage] = []
    try:
        # numpy overflow/invalid warnings are tallied: a case that warns and then
        # reads "ok" or is refused is still a pass, but worth a look.
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            outcome = read_case(suffix, data, deep)
    except _Timeout:
        outcome = "timeout"
    except StcError as exc:
        outcome = f"refused:{type(exc).__name__}"
    except FloatingPointError as exc:
        outcome = f"nonfinite: {exc}"
    except Exception as exc:  # the thing we hunt: any other exception is a bug
        outcome = f"crash:{type(exc).__name__}: {str(exc)[:120]}"
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, old)
    if caught and not outcome.startswith(BAD_PREFIXES):
        outcome += " (numpy warned)"
    return outcome, time.perf_counter() - t0


# -- seed files ---------------------------------------------------------------------------
def omniglot_dir() -> Path:
    """The shared Omniglot subset: ``$STC_SHARED_DIR/data/omniglot``, else beside the repo."""
    env = os.environ.get("STC_SHARED_DIR")
    if env:
        return Path(env) / "data" / "omniglot"
    return Path(__file__).resolve().parents[2] / "shared" / "data" / "omniglot"


def _omniglot_drawings(limit: int) -> list[tuple[str, list[np.ndarray]]]:
    """Up to *limit* drawings as lists of raw (N, 3) x, y, t_ms strokes (as in the files)."""
    root = omniglot_dir()
    out: list[tuple[str, list[np.ndarray]]] = []
    for path in sorted(root.rglob("*.txt"))[::97]:
        strokes: list[list[list[float]]] = [[]]
        for line in path.read_text(encoding="utf-8").split():
            if line == "START":
                continue
            if line == "BREAK":
                strokes.append([])
            else:
                strokes[-1].append([float(v) for v in line.split(",")])
        arrs = [np.array(s) for s in strokes if len(s) >= 2]
        if arrs:
            out.append((path.stem, arrs))
        if len(out) >= limit:
            break
    return out


def omniglot_json(strokes: list[np.ndarray]) -> bytes:
    """A drawing as ``stc-stroke`` JSON in the front plane (times in seconds).

    The first stroke is the space-time curve, the others key lines spread over the shot.
    """
    doc = {
        "format": "stc-stroke",
        "version": 1,
        "plane": {"origin": [0, 0, 0], "u": [0.01, 0, 0], "v": [0, 0, 0.01]},
        "strokes": [
            {"points": s[:, :2].tolist(), "t": (s[:, 2] / 1000.0).tolist()} for s in strokes
        ],
    }
    # A shot has one STC: the first stroke; the others become key lines through the shot.
    for i, rec in enumerate(doc["strokes"][1:], 1):  # type: ignore[index]
        rec.update(role="key", time=i / (len(strokes) - 1))
    return json.dumps(doc, indent=1).encode()


def omniglot_inkml(strokes: list[np.ndarray]) -> bytes:
    """A drawing as InkML with X, Y, T (ms) channels."""
    traces = "\n".join(
        "  <trace>" + ", ".join(f"{x:g} {y:g} {t:g}" for x, y, t in s) + "</trace>" for s in strokes
    )
    return (
        '<?xml version="1.0" encoding="UTF-8"?>\n<ink xmlns="http://www.w3.org/2003/InkML">\n'
        '  <traceFormat><channel name="X" type="decimal"/><channel name="Y" type="decimal"/>'
        '<channel name="T" type="integer" units="ms"/></traceFormat>\n'
        f"{traces}\n</ink>\n"
    ).encode()


def seed_files(n_omniglot: int = 3) -> list[tuple[str, str, bytes]]:
    """(name, suffix, bytes) of the files mutations start from."""
    out = []
    for p in sorted(package_data_path("strokes").iterdir()):
        if p.suffix in (".json", ".inkml", ".svg"):
            out.append((p.name, p.suffix, p.read_bytes()))
    for stem, strokes in _omniglot_drawings(n_omniglot):
        out.append((f"omniglot/{stem}.json", ".json", omniglot_json(strokes)))
        out.append((f"omniglot/{stem}.inkml", ".inkml", omniglot_inkml(strokes)))
    return out


# -- mutations ----------------------------------------------------------------------------
def _flip(data: bytes, rng: random.Random) -> bytes:
    b = bytearray(data)
    for _ in range(rng.randint(1, 4)):
        i = rng.randrange(len(b))
        b[i] = b[i] ^ (1 << rng.randrange(8)) if rng.random() < 0.5 else rng.randrange(256)
    return bytes(b)


def _truncate(data: bytes, rng: random.Random) -> bytes:
    return data[: rng.randrange(len(data))]


def _duplicate(data: bytes, rng: random.Random) -> bytes:
    a = rng.randrange(len(data))
    b = min(len(data), a + rng.randint(1, 400))
    at = rng.randrange(len(data) + 1)
    return data[:at] + data[a:b] * rng.randint(1, 3) + data[at:]


def _delete(data: bytes, rng: random.Random) -> bytes:
    a = rng.randrange(len(data))
    return data[:a] + data[a + rng.randint(1, 200) :]


def _numbers(data: bytes, rng: random.Random) -> bytes:
    spans = [m.span() for m in _NUMBER_RE.finditer(data)]
    if not spans:
        return _flip(data, rng)
    out = data
    for a, b in sorted(rng.sample(spans, min(len(spans), rng.randint(1, 3))), reverse=True):
        out = out[:a] + rng.choice(NUMBERS).encode() + out[b:]
    return out


def _perturb(data: bytes, rng: random.Random) -> bytes:
    """Numbers replaced by plausible ones (scaled, shifted, copied): files stay valid more often."""
    spans = [m.span() for m in _NUMBER_RE.finditer(data)]
    if not spans:
        return _flip(data, rng)
    out = data
    for a, b in sorted(rng.sample(spans, min(len(spans), rng.randint(1, 8))), reverse=True):
        v = float(out[a:b])
        new = rng.choice(
            [
                v * rng.uniform(-3, 3),
                v + rng.gauss(0, 1),
                0.0,
                v * 1e6,
                float(rng.randint(-3, 3)),
                v * (1 + 1e-15),
            ]
        )
        out = out[:a] + repr(new).encode() + out[b:]
    return out


def _syntax(data: bytes, rng: random.Random) -> bytes:
    at = rng.randrange(len(data) + 1)
    return data[:at] + rng.choice(SYNTAX) + data[at:]


MUTATIONS: dict[str, Callable[[bytes, random.Random], bytes]] = {
    "flip": _flip,
    "truncate": _truncate,
    "duplicate": _duplicate,
    "delete": _delete,
    "numbers": _numbers,
    "syntax": _syntax,
    "perturb": _perturb,
}


def mutated_cases(n: int, seed: int = 0) -> Iterator[tuple[str, str, bytes]]:
    """*n* (name, suffix, bytes) cases, each a seed file with 1-3 mutations (deterministic)."""
    rng = random.Random(seed)
    seeds = seed_files()
    for i in range(n):
        name, suffix, data = seeds[i % len(seeds)]
        # Half the cases only replace numbers: those stay parsable and reach evaluation.
        pool = ["numbers", "perturb", "perturb"] if rng.random() < 0.5 else list(MUTATIONS)
        ops = [rng.choice(pool) for _ in range(rng.randint(1, 3))]
        for op in ops:
            if data:
                data = MUTATIONS[op](data, rng)
        yield f"{name} #{i} {'+'.join(ops)}", suffix, data


# -- generated documents (hypothesis) -----------------------------------------------------
def strategies() -> dict[str, object]:
    """Hypothesis strategies of whole documents, by suffix (imported lazily: dev only).

    Mostly near-valid (well-formed points, known keys) so that cases get past the
    syntax checks into validation and evaluation; a listed strategy repeated in a
    ``one_of`` weighs it up.
    """
    from hypothesis import strategies as st

    def mostly(
        common: st.SearchStrategy,
        rare: st.SearchStrategy,  # type: ignore[type-arg]
        one_in: int = 4,
    ) -> st.SearchStrategy:  # type: ignore[type-arg]
        """*rare* in about one draw in *one_in*, else *common* (one_of would weigh them 1:1)."""
        return st.integers(1, one_in).flatmap(lambda k: rare if k == one_in else common)

    good = st.floats(-1e3, 1e3, allow_nan=False)
    weird = st.one_of(
        st.floats(allow_nan=False, allow_infinity=False, width=64),
        st.integers(-(10**20), 10**20),
        st.sampled_from([0.0, -0.0, 1e300, -1e300, 5e-324, 1e-300, 1e12, 1e13]),
    )
    num = mostly(good, weird)
    pair = st.tuples(num, num).map(list)
    point = mostly(pair, st.lists(num, max_size=3), 40)  # one bad point spoils a stroke
    n_pts = st.integers(0, 40)

    def _stroke(n: int) -> object:
        return st.fixed_dictionaries(
            {"points": st.lists(point, min_size=n, max_size=n)},
            optional={
                "t": st.one_of(
                    st.lists(st.floats(0, 0.05), min_size=n, max_size=n).map(
                        lambda d: np.cumsum(d).tolist()
                    ),
                    st.lists(num, max_size=n + 1),
                ),
                "pressure": st.lists(num, min_size=n, max_size=n),
                "role": st.sampled_from(["stc", "stc", "key", "wave", "twist", "secondary", "x"]),
                "time": st.one_of(st.floats(0, 1), num),
                "name": st.text(max_size=5),
                "parameterisation": st.sampled_from(["uniform", "time", "arc_length", "?"]),
            },
        )

    stroke = n_pts.flatmap(_stroke)  # type: ignore[arg-type]
    vec = st.one_of(st.tuples(num, num, num).map(list), st.lists(num, max_size=4))
    axis_u = st.sampled_from([[1, 0, 0], [0, 1, 0], [1, 1, 0]])
    axis_v = st.sampled_from([[0, 0, 1], [0, 1, 1], [1, 0, 0]])
    placement = st.one_of(
        st.fixed_dictionaries(
            {
                "plane": st.fixed_dictionaries(
                    {"origin": vec, "u": st.one_of(axis_u, vec), "v": st.one_of(axis_v, vec)}
                )
            }
        ),
        st.fixed_dictionaries({"camera": st.sampled_from(["Camera", ""])}),
        st.just({}),
    )
    json_any = st.recursive(
        st.none() | st.booleans() | num | st.text(max_size=6),
        lambda kids: (
            st.lists(kids, max_size=4) | st.dictionaries(st.text(max_size=6), kids, max_size=4)
        ),
        max_leaves=20,
    )
    extra = st.dictionaries(
        st.sampled_from(["fps", "frame_range", "name", "bogus"]),
        st.one_of(st.integers(-2, 200), st.lists(st.integers(-2, 200), max_size=3), json_any),
        max_size=2,
    )
    stroke_doc = st.builds(
        lambda place, strokes, more: {
            "format": "stc-stroke",
            "version": 1,
            **place,
            "strokes": strokes,
            **more,
        },
        placement,
        st.lists(stroke, min_size=1, max_size=3),
        extra,
    )
    idx = st.integers(-1, 3)
    keys = st.lists(st.fixed_dictionaries({"stroke": idx}, optional={"time": num}), max_size=3)
    layer = st.fixed_dictionaries(
        {"type": st.sampled_from(["keys", "wave", "twist", "secondary", "nope"])},
        optional={
            "stroke": idx,
            "keys": keys,
            "cycles": num,
            "width": num,
            "phase": num,
            "span": num,
            "wrap": st.sampled_from(["repeat", "clamp", "?"]),
            "body_line": st.sampled_from(["primary", "primary", "tail", ""]),
            "cans": st.lists(
                st.fixed_dictionaries({"angle": num}, optional={"stroke": idx, "t": num, "s": num}),
                max_size=3,
            ),
        },
    )
    base = st.one_of(
        st.fixed_dictionaries(
            {"stroke": idx},
            optional={
                "mode": st.sampled_from(["auto", "path", "bounce", "roll", "keys", "?"]),
                "b": num,
            },
        ),
        st.fixed_dictionaries({"keys": keys}),
        json_any,
    )
    shot_doc = st.builds(
        lambda place, strokes, b, layers, nseg: {
            "format": "stc-shot",
            "version": 1,
            **place,
            "strokes": strokes,
            "base": b,
            "layers": layers,
            "n_segments": nseg,
        },
        placement,
        st.lists(stroke, min_size=1, max_size=4),
        base,
        st.lists(layer, max_size=3),
        st.one_of(st.integers(-2, 300), num),
    )

    def _dumps(doc: object) -> bytes:
        return json.dumps(doc, allow_nan=True).encode()

    json_bytes = mostly(st.one_of(stroke_doc, shot_doc), json_any, 5).map(_dumps)

    def _fmt(v: float) -> str:
        return f"{v!r}"

    junk = st.sampled_from(
        ["-", "!", "'", '"', "?", "*", ",", "e", "1e999", "nan", "inf", "T", "F", "\n"]
    )
    sample = st.lists(num.map(_fmt), min_size=2, max_size=3).map(" ".join)
    trace = st.lists(mostly(sample, junk, 20), max_size=40).map(", ".join)
    good_channels = st.sampled_from([["X", "Y"], ["X", "Y", "T"], ["X", "Y", "F"]])
    channels = mostly(
        good_channels,
        st.lists(st.sampled_from(["X", "Y", "T", "F", "Z", "x"]), max_size=5),
    ).map(
        lambda names: (
            "<traceFormat>"
            + "".join(f'<channel name="{n}" type="decimal"/>' for n in names)
            + "</traceFormat>"
        )
    )
    inkml_bytes = st.builds(
        lambda fmt, traces: (
            '<ink xmlns="http://www.w3.org/2003/InkML">'
            + fmt
            + "".join(f"<trace>{t}</trace>" for t in traces)
            + "</ink>"
        ).encode(),
        mostly(st.just(""), channels, 2),
        st.lists(trace, min_size=1, max_size=3),
    )
    arity = {"M": 2, "L": 2, "H": 1, "V": 1, "C": 6, "S": 4, "Q": 4, "T": 2, "A": 7, "Z": 0}
    command = st.sampled_from(sorted(arity) + [c.lower() for c in arity]).flatmap(
        lambda c: st.lists(num.map(_fmt), min_size=arity[c.upper()], max_size=arity[c.upper()]).map(
            lambda a: " ".join([c, *a])
        )
    )
    svg_junk = st.sampled_from([",", "-", ".", "e", "1e400", "0", "1", "X", "M"])
    path_d = st.builds(
        lambda x, y, rest: " ".join([f"M {x!r} {y!r}", *rest]),
        num,
        num,
        st.lists(mostly(command, svg_junk, 20), max_size=12),
    )
    svg_bytes = st.builds(
        lambda ds, tf: (
            '<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 100 100">'
            + "".join(f'<path d="{d}"{tf}/>' for d in ds)
            + "</svg>"
        ).encode(),
        st.lists(path_d, min_size=1, max_size=3),
        mostly(st.just(""), st.sampled_from([' transform="rotate(45)"', ' fill="none"'])),
    )
    return {".json": json_bytes, ".inkml": inkml_bytes, ".svg": svg_bytes}


def _collector(found: list[bytes]) -> Callable[[bytes], None]:
    def collect(data: bytes) -> None:
        found.append(data)

    return collect


def generated_cases(n_per_kind: int, seed: int = 0) -> Iterator[tuple[str, str, bytes]]:
    """*n_per_kind* generated documents per reader, deterministic for a seed."""
    from hypothesis import HealthCheck, given, settings
    from hypothesis import seed as hypothesis_seed

    if n_per_kind <= 0:
        return
    for suffix, strategy in strategies().items():
        found: list[bytes] = []
        test = given(strategy)(_collector(found))
        # Seed 0: hypothesis' own derandomised stream; any other seed: a seeded one.
        test = settings(
            max_examples=n_per_kind,
            derandomize=seed == 0,
            database=None,
            deadline=None,
            suppress_health_check=list(HealthCheck),
        )(test)
        if seed:
            test = hypothesis_seed(seed)(test)
        test()
        for i, data in enumerate(found):
            yield f"generated{suffix} #{i}", suffix, data


def run(cases: Iterator[tuple[str, str, bytes]], budget: float, deep: bool = True) -> Tally:
    """Run cases and tally outcomes."""
    tally = Tally()
    for name, suffix, data in cases:
        outcome, seconds = run_case(suffix, data, budget, deep)
        tally.add(name, outcome, seconds, data)
    return tally


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cases", type=int, default=10_000, help="mutated cases (default 10000)")
    ap.add_argument("--generated", type=int, default=1000, help="generated cases per reader")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--budget", type=float, default=5.0, help="seconds per case")
    ap.add_argument("--shallow", action="store_true", help="read only, do not evaluate shots")
    args = ap.parse_args(argv)

    t0 = time.perf_counter()
    tally = run(mutated_cases(args.cases, args.seed), args.budget, not args.shallow)
    t1 = time.perf_counter()
    gen = run(generated_cases(args.generated, args.seed), args.budget, not args.shallow)
    t2 = time.perf_counter()
    for title, t, secs in (
        ("mutated real files", tally, t1 - t0),
        ("generated documents", gen, t2 - t1),
    ):
        print(f"== {title}: {t.total} cases in {secs:.1f} s")
        for outcome, count in t.counts.most_common():
            print(f"  {count:7d}  {outcome}")
        s, name, outcome = t.slowest
        print(f"  slowest: {s * 1000:.1f} ms  {name}  ({outcome})")
    bad = tally.bad + gen.bad
    for name, outcome, data in bad[:20]:
        print(f"BAD {name}: {outcome}\n    {data[:200]!r}")
    print(f"== {len(bad)} bad case(s)")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
