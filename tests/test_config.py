"""The experiment config: schema and consistency errors name the key (configs as TOML text)."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from slpv_cli.config import load_config
from slpv_cli.errors import ConfigError
from slpv_cli.pipeline import filter_info

BASE = """\
[model]
n = 3
m = 0

[signals]
time = "t"
u = "u"
y = "y"

[filter]
cutoff = 9.0
discretization = "zoh"

[identification]
window = 5.0

[bound]
method = "theorem"
eps_theta = 0.4055
eps_plus = 9.6

[[modes]]
name = "slow"
a0 = [-7, -3]
a1 = [-3, -1]
a2 = [-12, -6]
b0 = [3, 5]

[[modes]]
name = "fast"
a0 = [-13, -9]
a1 = [-7, -5]
a2 = [-20, -14]
b0 = [13, 15]
"""


def write(tmp_path: Path, text: str, name: str = "cfg.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def edit(old: str, new: str, text: str = BASE) -> str:
    assert text.count(old) == 1, f"{old!r} must occur once in the base config"
    return text.replace(old, new)


def config_error(tmp_path: Path, text: str) -> str:
    """The ConfigError message of loading `text` (and deriving the filter, where the window vs.
    transient check may live)."""
    path = write(tmp_path, text)
    with pytest.raises(ConfigError) as info:
        filter_info(load_config(path))
    msg = str(info.value)
    assert "\n" not in msg.strip(), "a config error is one line"
    assert str(path) in msg, "the message names the file"
    return msg


def test_base_config_is_valid(tmp_path: Path) -> None:
    cfg = load_config(write(tmp_path, BASE))
    assert (cfg.n, cfg.m, cfg.r, cfg.p) == (3, 0, 4, 3)
    assert cfg.names == ["a0", "a1", "a2", "b0"]
    assert cfg.window == 5.0
    assert [b.name for b in cfg.modes] == ["slow", "fast"]
    np.testing.assert_array_equal(cfg.modes[1].lo, [-13, -7, -20, 13])
    np.testing.assert_array_equal(cfg.modes[1].hi, [-9, -5, -14, 15])
    assert cfg.bound.method == "theorem"
    assert cfg.filter.discretization == "zoh"
    assert cfg.confirm_samples == 2
    assert filter_info(cfg).xi == pytest.approx(0.8889, abs=1e-4)


def test_sample_config_is_valid() -> None:
    root = Path(__file__).resolve().parent.parent
    cfg = load_config(root / "sample_logs" / "paper_example.toml")
    assert [b.name for b in cfg.modes] == ["1", "2"]
    assert cfg.signals.truth_states == ("x0", "x1", "x2")


def test_missing_required_key(tmp_path: Path) -> None:
    msg = config_error(tmp_path, edit("window = 5.0\n", "transient = 1.0\n"))
    assert "identification" in msg and "window" in msg


def test_missing_table(tmp_path: Path) -> None:
    msg = config_error(tmp_path, edit('[bound]\nmethod = "theorem"\n', '[bounds]\nmethod = "x"\n'))
    assert "bound" in msg


def test_wrong_type(tmp_path: Path) -> None:
    msg = config_error(tmp_path, edit("window = 5.0", 'window = "5"'))
    assert "identification.window" in msg
    assert "number" in msg


def test_unknown_key(tmp_path: Path) -> None:
    msg = config_error(tmp_path, edit("window = 5.0\n", "window = 5.0\nwindw = 4.0\n"))
    assert "windw" in msg and "identification" in msg
    assert "unknown" in msg.lower()


def test_unknown_table(tmp_path: Path) -> None:
    msg = config_error(tmp_path, BASE + "\n[plotting]\ncolor = 1\n")
    assert "plotting" in msg and "unknown" in msg.lower()


def test_box_lower_above_upper(tmp_path: Path) -> None:
    msg = config_error(tmp_path, edit("a1 = [-7, -5]", "a1 = [-5, -7]"))
    assert "'fast'" in msg and "a1" in msg
    assert "'slow'" not in msg


def test_box_lower_above_upper_first_mode(tmp_path: Path) -> None:
    msg = config_error(tmp_path, edit("b0 = [3, 5]", "b0 = [5, 3]"))
    assert "'slow'" in msg and "b0" in msg


def test_missing_parameter_in_mode(tmp_path: Path) -> None:
    msg = config_error(tmp_path, edit("a2 = [-20, -14]\n", ""))
    assert "'fast'" in msg and "a2" in msg
    assert "missing" in msg


def test_parameter_not_in_model(tmp_path: Path) -> None:
    msg = config_error(tmp_path, edit("b0 = [13, 15]", "b0 = [13, 15]\nb1 = [0, 1]"))
    assert "b1" in msg and "'fast'" in msg


def test_too_few_modes(tmp_path: Path) -> None:
    one = BASE[: BASE.index('[[modes]]\nname = "fast"')]
    msg = config_error(tmp_path, one)
    assert "modes" in msg


def test_duplicate_mode_names(tmp_path: Path) -> None:
    msg = config_error(tmp_path, edit('name = "fast"', 'name = "slow"'))
    assert "duplicate" in msg and "slow" in msg


def test_window_shorter_than_transient(tmp_path: Path) -> None:
    # ωc = 1 rad/s: ξ = 4 / 0.5 = 8 s > T = 2 s
    text = edit("cutoff = 9.0", "cutoff = 1.0", edit("window = 5.0", "window = 2.0"))
    msg = config_error(tmp_path, text)
    assert "identification.window" in msg
    assert re.search(r"\b8\b|8\.0", msg), "the message states ξ"


def test_window_vs_explicit_transient(tmp_path: Path) -> None:
    text = edit("window = 5.0", "window = 5.0\ntransient = 6.0")
    msg = config_error(tmp_path, text)
    assert "identification.window" in msg


def test_m_not_below_n(tmp_path: Path) -> None:
    msg = config_error(tmp_path, edit("m = 0", "m = 3"))
    assert "model.m" in msg


def test_lambdas_wrong_length(tmp_path: Path) -> None:
    msg = config_error(tmp_path, edit("cutoff = 9.0", "lambdas = [0.2, 0.02]"))
    assert "filter.lambdas" in msg
    assert "3" in msg  # the filter order it needs


def test_lambdas_right_length_accepted(tmp_path: Path) -> None:
    cfg = load_config(write(tmp_path, edit("cutoff = 9.0", "lambdas = [0.2222, 0.0247, 0.00137]")))
    assert cfg.filter.lambdas == (0.2222, 0.0247, 0.00137)
    assert filter_info(cfg).f_sup == pytest.approx(3.6391, abs=2e-4)


def test_cutoff_and_lambdas_both(tmp_path: Path) -> None:
    msg = config_error(tmp_path, edit("cutoff = 9.0", "cutoff = 9.0\nlambdas = [0.2, 0.02, 0.001]"))
    assert "filter" in msg and "cutoff" in msg and "lambdas" in msg


def test_unstable_lambdas(tmp_path: Path) -> None:
    msg = config_error(tmp_path, edit("cutoff = 9.0", "lambdas = [-0.2, 0.02, 0.001]"))
    assert "filter.lambdas" in msg


def test_fixed_without_delta(tmp_path: Path) -> None:
    text = edit('method = "theorem"\neps_theta = 0.4055\neps_plus = 9.6', 'method = "fixed"')
    msg = config_error(tmp_path, text)
    assert "bound" in msg and "delta" in msg


def test_fixed_with_delta_accepted(tmp_path: Path) -> None:
    text = edit(
        'method = "theorem"\neps_theta = 0.4055\neps_plus = 9.6', 'method = "fixed"\ndelta = 2'
    )
    cfg = load_config(write(tmp_path, text))
    assert cfg.bound.method == "fixed" and cfg.bound.delta == 2


def test_theorem_without_eps(tmp_path: Path) -> None:
    msg = config_error(tmp_path, edit("eps_plus = 9.6\n", ""))
    assert "bound" in msg and "eps_plus" in msg


def test_unknown_bound_method(tmp_path: Path) -> None:
    msg = config_error(tmp_path, edit('method = "theorem"', 'method = "magic"'))
    assert "bound.method" in msg


def test_bad_discretization(tmp_path: Path) -> None:
    msg = config_error(tmp_path, edit('discretization = "zoh"', 'discretization = "tustin"'))
    assert "filter.discretization" in msg


def test_not_toml(tmp_path: Path) -> None:
    msg = config_error(tmp_path, "[model\nn = 3")
    assert "TOML" in msg


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="no such config file"):
        load_config(tmp_path / "absent.toml")


def test_reading_a_config_and_a_csv_loads_no_identification_stack() -> None:
    """config.py imports nothing from ident/: loading a config and reading a CSV log leave
    scipy, numba and slpv_cli.ident out of the process (they cost seconds to import)."""
    import subprocess
    import sys

    root = Path(__file__).resolve().parents[1] / "sample_logs"
    code = (
        "import sys\n"
        "from pathlib import Path\n"
        "from slpv_cli.config import load_config\n"
        "from slpv_cli.io.read_log import read_log\n"
        f"cfg = load_config(Path({str(root / 'paper_example.toml')!r}))\n"
        f"raw = read_log(Path({str(root / 'paper_example.csv')!r}), cfg.signals)\n"
        "assert raw.y.size > 0\n"
        "heavy = sorted(m for m in sys.modules if m.split('.')[0] in ('scipy', 'numba')\n"
        "               or m.startswith('slpv_cli.ident'))\n"
        "print(' '.join(heavy))\n"
    )
    res = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=False, timeout=120
    )
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == ""


def test_observer_table_parsed_into_the_config(tmp_path: Path) -> None:
    from slpv_cli.config import ObserverConfig
    from slpv_cli.synth_run import synth_settings

    plain = load_config(write(tmp_path, BASE))
    assert plain.observer == ObserverConfig()
    assert plain.observer.design == "paper" and plain.observer.delta_a is None
    with pytest.raises(ConfigError, match=r"observer\.delta_A: required by the paper's design"):
        synth_settings(plain, None)
    decay = synth_settings(plain, "decay")
    assert (decay.design, decay.delta_a, decay.kappa, decay.mu) == ("decay", 0.0, 100.0, 1000.0)
    text = BASE + '\n[observer]\ndesign = "decay"\ndelta_A = 0.3\nmu = 50\n'
    cfg = load_config(write(tmp_path, text, "obs.toml"))
    assert cfg.observer == ObserverConfig(design="decay", delta_a=0.3, kappa=100.0, mu=50.0)
    assert synth_settings(cfg, "paper").design == "paper"  # --design overrides the table


SIM_TABLE = """
[simulation]
duration = 10.0
sample_time = 0.001

[simulation.input]
amplitudes = [3]
omegas = [10]

[[simulation.modes]]
name = "slow"
a0 = [-5, 0]
a1 = [-2, 0]
a2 = [-9, 0]
b0 = [4, 0]

[[simulation.schedule]]
start = 0.0
mode = "slow"
"""


def test_simulation_table_parsed_into_the_config(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    assert load_config(write(tmp_path, BASE)).simulation is None
    cfg = load_config(write(tmp_path, BASE + SIM_TABLE, "sim.toml"))
    spec = cfg.simulation
    assert spec is not None and (spec.n, spec.m) == (3, 0)
    assert (spec.duration, spec.sample_time, spec.num_samples) == (10.0, 0.001, 10_000)
    assert (spec.substeps, spec.seed, spec.rho_amplitude) == (10, 0, 0.0)  # the defaults
    assert [md.name for md in spec.modes] == ["slow"]
    bad = BASE + SIM_TABLE.replace('start = 0.0\nmode = "slow"', 'start = 0.0\nmode = "fast"')
    msg = config_error(tmp_path, bad)
    assert "simulation.schedule[0].mode: 'fast' is not a mode" in msg and "cfg.toml" in msg
    # the memory a simulation needs is checked when it runs, not when a config is read
    monkeypatch.setattr("slpv_cli.limits.available_memory", lambda: 1 << 20)
    cfg = load_config(write(tmp_path, BASE + SIM_TABLE, "sim.toml"))
    assert cfg.simulation is not None
    with pytest.raises(ConfigError, match="fit in memory"):
        cfg.simulation.check_memory()


def test_time_unit_is_one_of_four_and_needs_a_time_column(tmp_path: Path) -> None:
    ok = load_config(write(tmp_path, edit('time = "t"\n', 'time = "t"\ntime_unit = "ms"\n')))
    assert ok.signals.time_unit == "ms"
    assert load_config(write(tmp_path, BASE)).signals.time_unit is None
    msg = config_error(tmp_path, edit('time = "t"\n', 'time = "t"\ntime_unit = "min"\n'))
    assert "time_unit" in msg
    msg = config_error(tmp_path, edit('time = "t"\n', 'sample_time = 0.001\ntime_unit = "ms"\n'))
    assert "signals.time_unit = 'ms' needs signals.time" in msg
