"""Result files (issue 11): save/load over the declared FIELDS, T = 0, names that CSV
cannot hold, truncated or foreign files."""

from __future__ import annotations

import dataclasses
import io
import zipfile

import numpy as np
import pytest

from hrcr.result import FIELDS, Result


def make(T: int = 4, n: int = 4, S: int = 2, tip_ref: bool = True, **kw) -> Result:
    rng = np.random.default_rng(T * 100 + n * 10 + S)

    def a(*shape):
        return rng.normal(size=shape)

    coords = kw.pop("coordinates", [f"c{j}" for j in range(n)])
    states = kw.pop("state_names", [f"s{j}" for j in range(S)])
    return Result(t=np.arange(T) * 0.01, q=a(T, n), qd=a(T, n), q_ref=a(T, n), qd_ref=a(T, n),
                  qdd_ref=a(T, n), tau=a(T, n), states=a(T, S), tips=a(T, n // 2, 3),
                  coordinates=coords, state_names=states, meta={"controller": "x"},
                  tip_ref=a(T, 3) if tip_ref else None)


def test_fields_are_the_dataclass_arrays():
    names = {f.name for f in dataclasses.fields(Result)}
    assert {f.name for f in FIELDS} <= names
    for f in FIELDS:
        if f.optional:
            assert Result.__dataclass_fields__[f.name].default is None


@pytest.mark.parametrize("suffix", [".npz", ".csv"])
@pytest.mark.parametrize("T", [0, 1, 3])
def test_round_trip_including_zero_rows(tmp_path, suffix, T):
    res = make(T)
    back = Result.load(res.save(tmp_path / f"r{suffix}"))
    for f in FIELDS:
        np.testing.assert_array_equal(getattr(back, f.name), getattr(res, f.name))
    assert back.coordinates == res.coordinates and back.meta == res.meta


@pytest.mark.parametrize(("attr", "names", "needle"), [
    ("coordinates", ["a", "a", "b", "c"], "duplicate names ['a']"),
    ("coordinates", ["a,b", "c", "d", "e"], "'a,b' cannot be written to CSV"),
    ("state_names", ["x", "x"], "duplicate names ['x']"),
    ("state_names", ["new\nline", "y"], "cannot be written to CSV"),
])
def test_csv_refuses_names_it_cannot_hold_npz_keeps_them(tmp_path, attr, names, needle):
    res = make(3, **{attr: names})
    with pytest.raises(ValueError) as ei:
        res.save(tmp_path / "r.csv")
    assert needle in str(ei.value) and ".npz" in str(ei.value)
    assert not (tmp_path / "r.csv").exists()
    assert getattr(Result.load(res.save(tmp_path / "r.npz")), attr) == names


def test_truncated_or_edited_csv_is_refused(tmp_path):
    p = make(6).save(tmp_path / "r.csv")
    lines = p.read_text().splitlines(keepends=True)
    p.write_text("".join(lines[:-1]))
    with pytest.raises(ValueError, match=r"r\.csv has 5 data rows, its first line records 6"):
        Result.load(p)
    p.write_text("".join(lines[:-1]) + lines[-1][: len(lines[-1]) // 2])  # cut mid-line
    with pytest.raises(ValueError, match=r"r\.csv"):
        Result.load(p)
    p.write_text(lines[0] + lines[1].replace("q_c0_rad", "q_c9_rad") + "".join(lines[2:]))
    with pytest.raises(ValueError, match="header row does not match"):
        Result.load(p)
    p.write_text("t_s,q\n0,1\n")
    with pytest.raises(ValueError, match=r"r\.csv is not an hrcr result"):
        Result.load(p)


def _zip(members: dict) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **members)
    return buf.getvalue()


@pytest.mark.parametrize("content", [
    b"garbage",
    b"PK\x03\x04 truncated zip",
    _zip({"a": np.zeros(3)}),
    _zip({"t": np.array([{"x": 1}], dtype=object)}),
])
def test_foreign_npz_is_not_an_hrcr_result(tmp_path, content):
    p = tmp_path / "r.npz"
    p.write_bytes(content)
    with pytest.raises(ValueError) as ei:
        Result.load(p)
    msg = str(ei.value)
    assert msg.startswith(f"result file {p} is not an hrcr result"), msg
    assert "pickle" not in msg.lower() and "unsafe" not in msg.lower()


def test_npz_with_inconsistent_shapes_is_refused(tmp_path):
    res = make(4)
    p = res.save(tmp_path / "r.npz")
    with zipfile.ZipFile(p) as z:
        d = {n[:-4]: np.load(io.BytesIO(z.read(n))) for n in z.namelist()}
    d["q"] = d["q"][:2]
    p.write_bytes(_zip(d))
    with pytest.raises(ValueError, match=r"array 'q' has shape \(2, 4\): expected \(4, 4\)"):
        Result.load(p)


def test_missing_file_and_folder(tmp_path):
    with pytest.raises(ValueError, match="does not exist"):
        Result.load(tmp_path / "nope.csv")
    (tmp_path / "d.npz").mkdir()
    with pytest.raises(ValueError, match="is a folder"):
        Result.load(tmp_path / "d.npz")
