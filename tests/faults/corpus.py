"""The bad-input corpus: files under ``tests/data/bad/`` and the command each is given to.

``python tests/faults/corpus.py`` rewrites the data files and ``cases.yaml``;
:mod:`tests.faults.test_fault_inputs` runs every case. A case is a command
line (``{bad}`` is the corpus folder, ``{tmp}`` a fresh temporary folder)
and the text its one-line error must contain; ``accept: <why>`` instead
marks an input that is accepted on purpose.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import yaml

BAD = Path(__file__).resolve().parents[1] / "data" / "bad"


def _oval(n: int = 40, r: float = 5.0) -> list[list[float]]:
    return [[round(r * math.cos(2 * math.pi * i / n), 4), round(r * math.sin(2 * math.pi * i / n), 4)]
            for i in range(n)]


def _track(**changes: Any) -> dict[str, Any]:
    base: dict[str, Any] = {"name": "corpus", "closed": True, "spacing": 0.1, "width_left": 1.0,
                            "width_right": 1.0, "centerline": _oval()}
    base.update(changes)
    return {k: v for k, v in base.items() if v is not _DROP}


_DROP = object()

BOMB = """a: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]
b: &b [*a,*a,*a,*a,*a,*a,*a,*a,*a]
c: &c [*b,*b,*b,*b,*b,*b,*b,*b,*b]
d: &d [*c,*c,*c,*c,*c,*c,*c,*c,*c]
e: &e [*d,*d,*d,*d,*d,*d,*d,*d,*d]
f: &f [*e,*e,*e,*e,*e,*e,*e,*e,*e]
g: &g [*f,*f,*f,*f,*f,*f,*f,*f,*f]
h: &h [*g,*g,*g,*g,*g,*g,*g,*g,*g]
i: &i [*h,*h,*h,*h,*h,*h,*h,*h,*h]
"""


class _NoAliases(getattr(yaml, "CSafeDumper", yaml.SafeDumper)):  # type: ignore[misc]
    def ignore_aliases(self, data: Any) -> bool:
        return True


def _dump(data: Any) -> str:
    return yaml.dump(data, Dumper=_NoAliases, sort_keys=False, default_flow_style=None)


def track_files() -> dict[str, tuple[str | bytes, str]]:
    """Track files: name -> (content, expected message)."""
    pts = _oval()
    eight = [[round(5 * math.sin(2 * math.pi * i / 40), 4), round(3 * math.sin(4 * math.pi * i / 40), 4)]
             for i in range(40)]
    return {
        "track_alias_bomb.yaml": (BOMB, "YAML aliases (*name) are not accepted"),
        "track_alias_simple.yaml": (
            "name: corpus\nw: &w 1.0\nwidth_left: *w\nwidth_right: 1.0\ncenterline: " + json.dumps(pts) + "\n",
            "YAML aliases"),
        "track_duplicate_key.yaml": (_dump(_track()) + "spacing: 0.2\n", "appears twice"),
        "track_binary.yaml": (bytes(range(256)) * 4, "not UTF-8 text"),
        "track_latin1.yaml": ("name: caf\xe9\n".encode("latin-1"), "not UTF-8 text"),
        "track_empty.yaml": ("", "expected a mapping"),
        "track_list.yaml": ("- 1\n- 2\n", "expected a mapping"),
        "track_scalar.yaml": ("just text\n", "expected a mapping"),
        "track_syntax.yaml": ("name: [unclosed\n", "not valid YAML at line"),
        "track_tabs.yaml": ("name: x\n\tcenterline: []\n", "not valid YAML"),
        "track_deep_nesting.yaml": ("centerline: " + "[" * 5000 + "]" * 5000 + "\n", "nest"),
        "track_python_tag.yaml": ("name: !!python/object/apply:os.system ['true']\n", "not valid YAML"),
        "track_unknown_key.yaml": (_dump(_track(colour="red")), "unknown key 'colour'"),
        "track_missing_centerline.yaml": (_dump(_track(centerline=_DROP)), "centerline"),
        "track_centerline_string.yaml": (_dump(_track(centerline="0,0 1,1")), "centerline"),
        "track_centerline_3d.yaml": (_dump(_track(centerline=[[*p, 0.0] for p in pts])), "point 0"),
        "track_centerline_nan.yaml": (_dump(_track()).replace("- [5.0, 0.0]", "- [.nan, 0.0]"), "non-finite"),
        "track_centerline_inf.yaml": (_dump(_track()).replace("- [5.0, 0.0]", "- [.inf, 0.0]"), "non-finite"),
        "track_centerline_bool.yaml": (_dump(_track(centerline=[[True, False]] * 8)), "point 0"),
        "track_too_few_points.yaml": (_dump(_track(centerline=pts[:3:1])), "at least"),
        "track_repeated_point.yaml": (_dump(_track(centerline=[[1.0, 1.0]] * 20)), "at least"),
        "track_self_intersecting.yaml": (_dump(_track(centerline=eight)), "self-intersecting"),
        "track_width_negative.yaml": (_dump(_track(width_left=-1.0)), "width_left"),
        "track_width_zero.yaml": (_dump(_track(width_right=0.0)), "width_right"),
        "track_width_string.yaml": (_dump(_track(width_left="wide")), "width_left"),
        "track_width_length.yaml": (_dump(_track(width_left=[1.0, 1.0, 1.0])), "width_left"),
        "track_width_nan.yaml": (_dump(_track()).replace("width_left: 1.0", "width_left: .nan"), "width_left"),
        "track_width_huge.yaml": (_dump(_track(width_left=100.0, width_right=100.0)), "boundar"),
        "track_spacing_zero.yaml": (_dump(_track(spacing=0.0)), "spacing"),
        "track_spacing_negative.yaml": (_dump(_track(spacing=-0.1)), "spacing"),
        "track_spacing_string.yaml": (_dump(_track(spacing="fine")), "spacing"),
        "track_spacing_tiny.yaml": (_dump(_track(spacing=1e-6)), "nodes, more than the 200000 accepted"),
        "track_scaled_1e6.yaml": (_dump(_track(centerline=[[x * 1e6, y * 1e6] for x, y in pts],
                                               width_left=1e6, width_right=1e6)),
                                  "nodes, more than the 200000 accepted"),
        "track_huge_int.yaml": (_dump(_track()).replace("- [5.0, 0.0]", "- [1" + "0" * 400 + ", 0.0]"),
                                "non-finite"),
        "track_name_traversal.yaml": (_dump(_track(name="../../outside")), "becomes part of file names"),
        "track_name_absolute.yaml": (_dump(_track(name="/etc/cron.d/x")), "becomes part of file names"),
        "track_name_dotdot.yaml": (_dump(_track(name="..")), "becomes part of file names"),
        "track_name_dash.yaml": (_dump(_track(name="-rf")), "becomes part of file names"),
        "track_name_newline.yaml": (_dump(_track(name="a\nb")), "becomes part of file names"),
        "track_name_empty.yaml": (_dump(_track(name="")), "non-empty string"),
        "track_name_number.yaml": (_dump(_track(name=5)), "non-empty string"),
        "track_name_long.yaml": (_dump(_track(name="x" * 300)), "longer than 64"),
        "track_name_huge.yaml": (_dump(_track(name="y" * 200_000)), "longer than 64"),
        "track_description_list.yaml": (_dump(_track(description=["a"])), "description"),
        "track_closed_false.yaml": (_dump(_track(closed=False)), "closed"),
        "track_long_value.yaml": (_dump(_track(spacing="z" * 200_000)), "spacing"),
        "track_centerline.txt": ("0,0\n1,1\n", "unknown track file type"),
        "track_csv_text.csv": ("x,y,w_right,w_left\nfoo,bar,1,1\n", "not a number"),
        "track_csv_columns.csv": ("0,0,1\n1,0,1\n1,1,1\n0,1,1\n", "column"),
        "track_csv_nan.csv": ("".join(f"{x},{y},1,1\n" for x, y in pts).replace("5.0,0.0", "nan,0.0", 1),
                              "non-finite"),
        "track_csv_empty.csv": ("", "no track points"),
        "track_csv_binary.csv": (b"\x00\xff\xfe" * 100, "not UTF-8 text"),
    }


def accepted_files() -> dict[str, tuple[str | bytes, str]]:
    """Unusual but valid inputs, accepted on purpose: name -> (content, why)."""
    return {
        "ok_name_spaces.yaml": (_dump(_track(name="Club circuit (short) v2.1")),
                                "a name of letters, digits, spaces and . ( ) is a valid file-name part"),
        "ok_bom.yaml": ("\ufeff" + _dump(_track()), "a UTF-8 byte-order mark is allowed before the document"),
        "ok_crlf.yaml": (_dump(_track()).replace("\n", "\r\n"), "Windows line ends are allowed"),
        "ok_widths_per_point.yaml": (_dump(_track(width_left=[1.0 + 0.01 * i for i in range(40)])),
                                     "widths may be given per centerline point"),
        "ok_many_points.yaml": (_dump(_track(centerline=_oval(20_000, 200.0), spacing=0.1)),
                                "20 000 points and 12 566 nodes stay under the 200 000 cap"),
    }


def vehicle_files() -> dict[str, tuple[str | bytes, str]]:
    """Vehicle override files: name -> (content, expected message)."""
    return {
        "vehicle_alias_bomb.yaml": (BOMB, "YAML aliases"),
        "vehicle_binary.yaml": (bytes(range(256)), "not UTF-8 text"),
        "vehicle_unknown_key.yaml": ("wings: 2\n", "unknown key 'wings'"),
        "vehicle_duplicate_key.yaml": ("mass: 3.5\nmass: 4.0\n", "appears twice"),
        "vehicle_mass_string.yaml": ("mass: heavy\n", "mass: expected a number, got 'heavy'"),
        "vehicle_mass_negative.yaml": ("mass: -3.7\n", "mass"),
        "vehicle_mass_nan.yaml": ("mass: .nan\n", "must be finite"),
        "vehicle_mass_bool.yaml": ("mass: true\n", "expected a number"),
        "vehicle_list.yaml": ("- mass\n", "expected a mapping"),
        "vehicle_mu_zero.yaml": ("mu: 0\n", "mu"),
        "vehicle_long_value.yaml": ("mass: " + json.dumps(["9" * 1000] * 200) + "\n", "mass: expected a number"),
    }


def config_files() -> dict[str, tuple[str | bytes, str]]:
    """Tuning configs: name -> (content, expected message)."""
    return {
        "config_alias_bomb.yaml": (BOMB, "YAML aliases (*name) are not accepted"),
        "config_binary.yaml": (b"\x7fELF\x02\x01\x01" + bytes(range(256)), "not UTF-8 text"),
        "config_unknown_section.yaml": ("turbo: true\n", "unknown key 'turbo'"),
        "config_duplicate_key.yaml": ("objective:\n  kind: ofr\nobjective:\n  kind: baseline\n", "appears twice"),
        "config_list.yaml": ("- objective\n", "expected a mapping"),
        "config_horizon_min.yaml": ("space:\n  horizon: {min: 1}\n", "horizon: min: must be an integer >= 2"),
        "config_horizon_max.yaml": ("space:\n  horizon: {min: 2, max: 500}\n", "within 2-120 stages"),
        "config_horizon_string.yaml": ("space:\n  horizon: {min: two}\n", "min: must be an integer, got 'two'"),
        "config_dims_unknown.yaml": ("space:\n  dims: [{name: q_zz, low: 1, high: 2}]\n", "q_zz"),
        "config_dims_reversed.yaml": ("space:\n  dims: [{name: q_v, low: 5, high: 1}]\n", "low"),
        "config_dims_outside.yaml": ("space:\n  dims: [{name: q_v, low: 1, high: 500}]\n", "q_v"),
        "config_dims_float_np.yaml": ("space:\n  fixed: {xi: -0.5}\n", "xi"),
        "config_seed_string.yaml": ("optimizer:\n  seed: abc\n", "seed: expected an integer, got 'abc'"),
        "config_seed_float.yaml": ("optimizer:\n  seed: 1.5\n", "seed: expected an integer"),
        "config_laps_negative.yaml": ("laps:\n  timed: -1\n", "timed"),
        "config_laps_zero.yaml": ("laps:\n  timed: 0\n", "timed"),
        "config_objective_kind.yaml": ("objective:\n  kind: fastest\n", "kind"),
        "config_objective_nan.yaml": ("objective:\n  t_lb: .nan\n", "must be finite"),
        "config_race_string.yaml": ("race: fast\n", "race"),
        "config_deep.yaml": ("objective: " + "[" * 3000 + "]" * 3000 + "\n", "nest"),
        "config_long_value.yaml": ("optimizer:\n  seed: '" + "8" * 200_000 + "'\n", "seed: expected an integer"),
        "config_syntax.yaml": ("objective: {kind: ofr\n", "not valid YAML"),
    }


def params_files() -> dict[str, tuple[str | bytes, str]]:
    """Params files for ``vpbo race --params``: name -> (content, expected message)."""
    theta = {"N_p": 24, "q_v": 4.16, "gamma": 6.93, "q_con": 2.47, "q_lag": 1.1, "q_dv": 11.89,
             "q_ddelta": 26.99, "q_dvp": 17.45, "xi": 0.24}

    def params(**changes: Any) -> str:
        data: dict[str, Any] = {"planner": "vpmpcc", "theta": dict(theta)}
        for k, v in changes.items():
            if k in theta:
                data["theta"][k] = v
            else:
                data[k] = v
        return json.dumps(data)

    return {
        "params_binary.json": (bytes(range(256)), "not UTF-8 text"),
        "params_not_json.json": ("{planner: vpmpcc}", "not valid JSON (line 1)"),
        "params_empty.json": ("", "not valid JSON"),
        "params_list.json": ("[1, 2]", "params"),
        "params_deep.json": ("[" * 100_000 + "]" * 100_000, "nested too deeply"),
        "params_deep_theta.json": ('{"planner": "vpmpcc", "theta": ' + "[" * 100_000 + "]" * 100_000 + "}",
                                   "nested too deeply"),
        "params_missing_theta.json": ('{"planner": "vpmpcc"}', "missing key 'theta'"),
        "params_theta_list.json": ('{"planner": "vpmpcc", "theta": [1, 2]}', "'theta' must be an object"),
        "params_planner_unknown.json": (params(planner="ppc"), "planner"),
        "params_np_huge.json": (params(N_p=500), "N_p"),
        "params_np_float.json": (params(N_p=24.5), "N_p"),
        "params_np_string.json": (params(N_p="24"), "N_p"),
        "params_qv_negative.json": (params(q_v=-1.0), "q_v"),
        "params_xi_outside.json": (params(xi=5.0), "xi"),
        "params_nan.json": (params().replace("4.16", "NaN"), "q_v must be finite"),
        "params_infinity.json": (params().replace("4.16", "Infinity"), "q_v must be finite"),
        "params_1e400.json": (params().replace("4.16", "1e400"), "q_v must be finite"),
        "params_theta_extra.json": (params(q_extra=1.0), "q_extra"),
        "params_theta_missing.json": (json.dumps({"planner": "vpmpcc", "theta": {"N_p": 24}}), "q_v"),
        "params_info_list.json": (params(info=[1]), "'info' must be an object"),
        "params_track_number.json": (params(track=5), "'track' must be a string"),
        "params_long_value.json": (params(N_p="n" * 200_000), "N_p"),
    }


def cases() -> list[dict[str, Any]]:
    """Every case: ``{"name", "argv", "expect"}`` or ``{"name", "argv", "accept"}``."""
    out: list[dict[str, Any]] = []
    for name, (_, expect) in track_files().items():
        out.append({"name": f"tracks info {name}", "argv": ["tracks", "info", "{bad}/" + name], "expect": expect})
    for name, (_, why) in accepted_files().items():
        out.append({"name": f"tracks info {name}", "argv": ["tracks", "info", "{bad}/" + name], "accept": why})
    for name in ("track_alias_bomb.yaml", "track_name_traversal.yaml", "track_spacing_tiny.yaml",
                 "track_binary.yaml"):
        out.append({"name": f"tune {name}", "expect": track_files()[name][1],
                    "argv": ["tune", "{bad}/" + name, "--iterations", "1", "--validate-laps", "0"]})
        out.append({"name": f"race {name}", "expect": track_files()[name][1],
                    "argv": ["race", "--track", "{bad}/" + name, "--laps", "1", "--out", "{tmp}/race"]})
        out.append({"name": f"raceline {name}", "expect": track_files()[name][1],
                    "argv": ["raceline", "{bad}/" + name]})
    for name, (_, expect) in vehicle_files().items():
        out.append({"name": f"raceline --vehicle {name}", "expect": expect,
                    "argv": ["raceline", "oval", "--vehicle", "{bad}/" + name]})
    for name, (_, expect) in config_files().items():
        out.append({"name": f"tune --config {name}", "expect": expect,
                    "argv": ["tune", "oval", "--config", "{bad}/" + name, "--out", "{tmp}/tune",
                             "--iterations", "1", "--validate-laps", "0"]})
    for name, (_, expect) in params_files().items():
        out.append({"name": f"race --params {name}", "expect": expect,
                    "argv": ["race", "--params", "{bad}/" + name, "--track", "oval", "--laps", "1",
                             "--out", "{tmp}/race"]})
    arg_cases: list[tuple[str, list[str], str]] = [
        ("tracks generate --seed -1", ["tracks", "generate", "--seed", "-1", "--out", "{tmp}/t.yaml"], "x>=0"),
        ("tracks generate --seed abc", ["tracks", "generate", "--seed", "abc"], "is not a valid integer"),
        ("tracks generate without --seed", ["tracks", "generate"], "Missing option '--seed'"),
        ("tracks generate --out bad suffix", ["tracks", "generate", "--seed", "1", "--out", "{tmp}/t.txt"],
         "must end in .yaml"),
        ("tracks generate --out under /proc", ["tracks", "generate", "--seed", "1", "--out", "/proc/vpbo/t.yaml"],
         "/proc"),
        ("tracks generate --out under a file", ["tracks", "generate", "--seed", "1", "--out",
                                                "{bad}/params_list.json/t.yaml"], "not a directory"),
        ("tracks generate --out a directory", ["tracks", "generate", "--seed", "1", "--out", "{bad}"],
         "is a directory"),
        ("tracks info missing file", ["tracks", "info", "{tmp}/nothing.yaml"], "no such track file"),
        ("tracks info a directory", ["tracks", "info", "{bad}"], "not a regular file"),
        ("tracks export to a file", ["tracks", "export", "oval", "{bad}/params_list.json"], "not a directory"),
        ("tracks export --resolution 0", ["tracks", "export", "oval", "{tmp}/exp", "--resolution", "0"],
         "resolution"),
        ("raceline --friction-scale 0", ["raceline", "oval", "--friction-scale", "0"], "friction"),
        ("raceline unknown track", ["raceline", "no_such_track"], "no such track file"),
        ("race --laps -1", ["race", "--track", "oval", "--laps", "-1"], "--laps"),
        ("race --latency 2", ["race", "--track", "oval", "--latency", "2"], "--latency"),
        ("race --planner bogus", ["race", "--track", "oval", "--planner", "bogus"], "--planner"),
        ("race --out under /proc", ["race", "--track", "oval", "--laps", "1", "--out", "/proc/vpbo"], "/proc"),
        ("race --out under a file", ["race", "--track", "oval", "--laps", "1", "--out",
                                     "{bad}/params_list.json/out"], "not a directory"),
        ("race --params missing", ["race", "--params", "{tmp}/none.json", "--track", "oval"], "file not found"),
        ("race --params a directory", ["race", "--params", "{bad}", "--track", "oval"], "directory"),
        ("race --vehicle binary file", ["race", "--track", "oval", "--laps", "1", "--vehicle",
                                        "{bad}/vehicle_binary.yaml"], "not UTF-8"),
        ("tune --vehicle binary file", ["tune", "oval", "--iterations", "1", "--vehicle",
                                        "{bad}/vehicle_binary.yaml"], "not UTF-8"),
        ("tune --iterations -1", ["tune", "oval", "--iterations", "-1"], "--iterations"),
        ("tune --workers 0", ["tune", "oval", "--workers", "0"], "--workers"),
        ("tune --seed -3", ["tune", "oval", "--seed", "-3"], "--seed"),
        ("tune --objective bogus", ["tune", "oval", "--objective", "bogus"], "--objective"),
        ("tune --out under /proc", ["tune", "oval", "--iterations", "1", "--out", "/proc/vpbo"], "/proc"),
        ("tune --out under a file", ["tune", "oval", "--iterations", "1", "--out", "{bad}/params_list.json/o"],
         "is not a directory"),
        ("tune --out a file", ["tune", "oval", "--iterations", "1", "--out", "{bad}/params_list.json"],
         "file"),
        ("tune --config missing", ["tune", "oval", "--config", "{tmp}/none.yaml"], "file not found"),
        ("tune --config a directory", ["tune", "oval", "--config", "{bad}"], "directory"),
        ("tune unknown track", ["tune", "no_such_track"], "no such track file"),
        ("tune --scheduler nonsense", ["tune", "oval", "--iterations", "1", "--scheduler", "nonsense://x"],
         "Dask"),
    ]
    for name, argv, expect in arg_cases:
        out.append({"name": name, "argv": argv, "expect": expect})
    return out


def write_corpus(folder: Path = BAD) -> int:
    """Write every data file and ``cases.yaml`` into ``folder``; the number of cases."""
    folder.mkdir(parents=True, exist_ok=True)
    files = {**track_files(), **accepted_files(), **vehicle_files(), **config_files(), **params_files()}
    for name, (content, _) in files.items():
        path = folder / name
        if isinstance(content, bytes):
            path.write_bytes(content)
        else:
            path.write_text(content, encoding="utf-8")
    all_cases = cases()
    header = "# Generated by: python tests/faults/corpus.py (do not edit by hand)\n"
    (folder / "cases.yaml").write_text(header + yaml.safe_dump(all_cases, sort_keys=False, width=120,
                                                                allow_unicode=True), encoding="utf-8")
    return len(all_cases)


if __name__ == "__main__":
    print(f"{write_corpus()} cases in {BAD}")
