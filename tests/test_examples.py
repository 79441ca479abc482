"""Every script in examples/ runs as it is and writes its figures where it is told."""

import os
import re
import subprocess
import sys
from pathlib import Path

import crashctl as cc

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def run_example(name, tmp_path, *args, env_out=False):
    out = tmp_path / "figures"
    env = dict(os.environ, MPLBACKEND="Agg")
    env.pop("CRASHCTL_EXAMPLES_OUT", None)
    argv = [sys.executable, str(EXAMPLES / name), *args]
    if env_out:
        env["CRASHCTL_EXAMPLES_OUT"] = str(out)
    else:
        argv += ["--out", str(out)]
    proc = subprocess.run(argv, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    return proc.stdout, out


def pngs(folder):
    files = sorted(p.name for p in folder.iterdir())
    for f in files:
        assert (folder / f).read_bytes()[:4] == b"\x89PNG", f
    return files


def test_every_example_is_tested():
    scripts = sorted(p.name for p in EXAMPLES.glob("*.py"))
    # compatibility.py is run by tests/test_collision.py, fidelity.py by tests/test_fidelity.py
    assert scripts == ["compatibility.py", "design_study.py", "fidelity.py", "fit_nhtsa_10146.py",
                       "hybrid_pole_zero_bode.py", "reproduce_paper.py"]


def test_reproduce_paper(tmp_path):
    stdout, out = run_example("reproduce_paper.py", tmp_path)
    h1 = cc.Hybrid1.from_coefficients(-32.75, 684.60, -500.00, m=873.0)
    r = h1.crash(cc.kmh(35))
    assert f"C = {100 * r.max_crush:.2f} cm (paper 52)" in stdout
    assert f"t_m = {1e3 * r.time_of_max_crush:.1f} ms (paper 104)" in stdout
    assert f"{h1.k2:>10.6g}" in stdout and "584330" in stdout
    assert "5074.049 (paper 5074)" in stdout and "1880511 (paper 1880511)" in stdout
    assert pngs(out) == ["paper_energy.png", "paper_kinematics.png", "paper_two_mass.png"]


def test_fit_nhtsa_10146(tmp_path):
    stdout, out = run_example("fit_nhtsa_10146.py", tmp_path, env_out=True)
    best = cc.compare(cc.datasets.nhtsa_10146()).best     # the example fits compare's defaults
    assert f"best: {best.model!r}, crush RMSE {best.statistics.rmse * 1e3:.2f} mm" in stdout
    assert "rank  model" in stdout and "Hybrid1 fitted on" in stdout
    assert pngs(out) == ["energy.png", "kinematics.png", "pulse_raw_vs_cfc60.png"]


def test_hybrid_pole_zero_bode(tmp_path):
    stdout, out = run_example("hybrid_pole_zero_bode.py", tmp_path)
    # the two hybrids' transfer functions and frequency responses agree to rounding
    for value in re.findall(r"over 0.1-1000 rad/s: ([0-9.e+-]+)", stdout):
        assert float(value) < 1e-12
    for value in re.findall(r"max \|impulse response - crash\| = ([0-9.e+-]+) m", stdout):
        assert float(value) < 1e-10
    paper = cc.Hybrid1.from_coefficients(-32.75, 684.60, -500.00, m=873.0)
    assert f"({paper.pole_case})" in stdout
    assert pngs(out) == ["bode.png", "bode_ct.png", "pole_zero.png", "pole_zero_ct.png"]


def test_design_study(tmp_path):
    stdout, out = run_example("design_study.py", tmp_path, "--grid", "11")
    assert "kelvin: 121 designs" in stdout and "hybrid1: 121 designs" in stdout
    # the fitted design is the middle of the grid: its metrics are the fit's
    kelvin = cc.fit("kelvin", cc.datasets.nhtsa_10146()).model
    r = kelvin.crash(cc.kmh(57.09))
    assert f"fitted design: C = {r.max_crush:.3f} m, peak {cc.ms2_to_g(r.peak_deceleration):.1f} g" in stdout
    assert pngs(out) == ["design_study.png"]


def test_examples_default_to_a_temporary_folder(tmp_path):
    env = dict(os.environ, MPLBACKEND="Agg")
    env.pop("CRASHCTL_EXAMPLES_OUT", None)
    proc = subprocess.run([sys.executable, str(EXAMPLES / "reproduce_paper.py")], cwd=tmp_path,
                          env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    folder = Path(proc.stdout.strip().splitlines()[-1].removeprefix("figures: "))
    try:
        assert folder.is_dir() and folder.parent != tmp_path
        assert list(tmp_path.iterdir()) == []           # nothing written where it ran
    finally:
        import shutil
        shutil.rmtree(folder, ignore_errors=True)


# ---------------------------------------------------------------------------
# the README's code runs as written

README = Path(__file__).resolve().parents[1] / "README.md"


def _blocks(text, lang):
    return re.findall(rf"^```{lang}\n(.*?)^```", text, flags=re.MULTILINE | re.DOTALL)


def test_readme_quick_start_has_the_two_commands():
    text = README.read_text(encoding="utf-8")
    quick = text.split("## Quick start", 1)[1].split("\n## ", 1)[0]
    assert _blocks(quick, "") == ['python -m pip install . && crashctl report\n',
                                  'python -m pip install -e ".[test]" && python -m pytest -q\n']


def test_readme_python_blocks_run(tmp_path):
    text = README.read_text(encoding="utf-8")
    blocks = _blocks(text, "python")
    assert len(blocks) >= 2
    env = dict(os.environ, MPLBACKEND="Agg")
    for code in blocks:
        proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env,
                              capture_output=True, text=True, timeout=600)
        assert proc.returncode == 0, proc.stderr
        assert "False" not in proc.stdout, proc.stdout      # the printed checks hold


def test_readme_command_examples_run(tmp_path):
    import shlex

    text = README.read_text(encoding="utf-8")
    cli = text.split("## The command line", 1)[1].split("\n## ", 1)[0]
    lines = [line for block in _blocks(cli, "") for line in block.splitlines() if line.strip()]
    assert lines and all(line.startswith("crashctl ") for line in lines)
    env = dict(os.environ, MPLBACKEND="Agg")
    for line in lines:
        argv = [sys.executable, "-m", "crashctl", *shlex.split(line)[1:]]
        proc = subprocess.run(argv, cwd=tmp_path, env=env, capture_output=True, text=True,
                              timeout=600)
        assert proc.returncode == 0, (line, proc.stderr)
    assert (tmp_path / "camry-report" / "summary.md").exists()
    assert (tmp_path / "kelvin.png").exists()
    assert len(list((tmp_path / "paper-figures").iterdir())) == 5


def test_readme_accuracy_table_is_what_the_report_computes():
    from crashctl import report

    text = README.read_text(encoding="utf-8")
    section = text.split("## Accuracy on the built-in test", 1)[1].split("\n## ", 1)[0]
    pulse = cc.datasets.nhtsa_10146()
    comparison = cc.compare(pulse, models=report.DEFAULT_MODELS)
    summary = report.summary_markdown(pulse.integrate(), comparison, pulse=pulse)
    table = [line for line in summary.split("## Ranking", 1)[1].split("## Models", 1)[0].splitlines()
             if line.startswith("|")]
    readme_table = [line for line in section.splitlines() if line.startswith("|")]
    # regenerate the README's table from `crashctl report`'s summary.md when this fails
    assert readme_table == table, "\n".join(table)
    assert f"n_eff = {comparison.n_eff:.4g} independent" in " ".join(section.split())
    m = pulse.metrics
    assert f"C = {m.max_crush:.4f} m at t_m = {1e3 * m.time_of_max_crush:.2f} ms" in section
    h1 = comparison["hybrid1"].model
    assert f"k1 = {round(h1.k1):,} N/m".replace(",", " ") in section
    staged = comparison["three-stage+unloading"]
    law = staged.model.loading
    flat = " ".join(section.split())
    assert comparison.best is staged
    assert (f"rises at k1 = {round(law.k1):,} N/m to {law.spring_force(law.d1) / 1e3:.0f} kN at "
            f"d1 = {law.d1:.3f} m").replace(",", " ") in flat
    assert f"to d2 = {law.d2:.3f} m, and stiffens at k3 = " + f"{round(law.k3):,} N/m".replace(",", " ") \
        in flat
    assert law.k2 < 1e-3 * law.k1 and any(n.startswith("not determined by the data: k2")
                                         for n in staged.notes)
    assert (f"crush RMSE is {1e3 * staged.contact_statistics.rmse:.2f} mm and its t_m within "
            f"{abs(staged.metrics['time_of_max_crush']['error_percent']):.1f} %; its peak "
            f"deceleration is still {-staged.metrics['peak_deceleration']['error_percent']:.1f} "
            f"% low") in flat


def _readme_section(title):
    text = README.read_text(encoding="utf-8")
    return " ".join(text.split(f"## {title}", 1)[1].split("\n## ", 1)[0].split())


def test_readme_channels_figures_are_what_the_code_computes():
    from crashctl.datasets.occupants import nhtsa_10146_chest
    from test_fit_signals import DOCUMENTED

    section = _readme_section("More than one channel")
    pulse = cc.datasets.nhtsa_10146()
    kin = pulse.integrate()
    force = cc.datasets.nhtsa_10146_barrier_force()
    impulse, m_dv = force.impulse(), pulse.mass * kin.metrics.delta_v
    assert f"impulse is {impulse / 1e3:.2f} kN·s against m·ΔV = {m_dv / 1e3:.2f} kN·s" in section
    assert f"({impulse / m_dv:.3f}: both channels agree within {100 * (impulse / m_dv - 1):.1f} %)" \
        in section
    fd = cc.force_deflection(pulse, force)
    assert f"{fd.energy / 1e3:.1f} kJ, {fd.ratio:.3f} × ½mv0²" in section
    # the joint two-mass fits: the figures tests/test_fit_signals.py checks against the code
    for test, row in DOCUMENTED.items():
        p, r = row["parameters"], row["rmse"]
        assert (f"| NHTSA {test} | {p['m1']:.0f} ± " in section
                and f"| {p['m2']:.0f} ± " in section), test
        assert f"| {1e3 * r['crush']:.1f} mm | {r['force'] / 1e3:.1f} kN (" in section, test
    for seat in ("driver", "passenger"):
        fit = cc.fit_occupant(pulse, nhtsa_10146_chest(seat))
        par, se = fit.parameters, fit.standard_errors
        (peak, t_peak), (model, t_model) = fit.measured_peak, fit.model_peak
        assert (f"| {par['omega']:.2f} ± {se['omega']:.2f} | {par['zeta']:.3f} | "
                f"{1e3 * par['gap']:.1f} | {fit.rsquare:.3f} | {peak / cc.G0:.2f} g at "
                f"{1e3 * t_peak:.1f} ms | {model / cc.G0:.2f} g at {1e3 * t_model:.1f} ms |") \
            in section, seat
    s = kin.severity
    assert (f"OLC {s.olc_g:.2f} g, ESW {s.esw / cc.G0:.2f} g, "
            f"{s.mean_deceleration_to_stop / cc.G0:.2f} g to zero velocity at "
            f"{1e3 * s.time_to_zero_velocity:.2f} ms") in section
