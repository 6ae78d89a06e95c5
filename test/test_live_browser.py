"""The flutter-test console in a real headless browser (Debian's ``chromium`` + ``chromium-driver``,
driven by selenium; .ci/run installs them): the page loads from the rig's own server, live data
arrive, the V-g plot shows the monitor's estimates as points beside the model's p-k curves, and a
set-point typed into the page changes the tunnel's /tunnel/airspeed, and its "controller off" button
switches the controller off (``/controller/enable``). A screenshot is saved under the
test's temporary directory (and into ``$VSCL_RIG_SCREENSHOT_DIR`` when set).

The estimates and the prediction are published by the test in the documented layout of
``/monitor/estimates`` and ``/monitor/predictions``: the console only displays them, and this test
checks that it does; they are not identified from data here.
"""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import held_ros_domain, ros_environment
from rig_fixtures import REPO, Probe, build_rig_model, stop_process, write_profile

pytestmark = pytest.mark.ros
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CHROMEDRIVER = shutil.which("chromedriver")
VSCL_RIG = [sys.executable, "-m", "vscl_rig.cli"]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def rig_model(tmp_path_factory):
    return build_rig_model(tmp_path_factory.mktemp("rig_model"))


@pytest.fixture
def browser():
    if not (CHROMIUM and CHROMEDRIVER):
        pytest.skip("chromium and chromium-driver are not installed (apt-get install chromium chromium-driver)")
    try:
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service
    except ImportError:
        pytest.skip("selenium is not installed (pip install selenium)")
    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                "--window-size=1200,1000", "--no-first-run", "--disable-extensions"):
        options.add_argument(arg)
    driver = webdriver.Chrome(service=Service(CHROMEDRIVER), options=options)
    driver.set_page_load_timeout(60)
    driver.set_script_timeout(30)
    yield driver
    driver.quit()


#: the monitor's track ids of the two lowest modes in :func:`_publish_monitor`
TRACKS = (4, 9)


def _publish_monitor(node, pubs, model, airspeeds):
    """Estimates of the two lowest modes at the given airspeeds (values on the model's p-k curves plus
    an offset, so that points and curves are distinguishable) and one prediction, in the documented layout.
    The lower mode is missing at the second airspeed, so that the second mode's per-update index
    (``mode``) is 1 there and 2 elsewhere; its track id (:data:`TRACKS`) is the same throughout."""
    import numpy as np
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension

    table = np.asarray(model.pk_table)
    for i, v in enumerate(airspeeds):
        rows = []
        present = (2,) if i == 1 else (1, 2)
        for index, mode in enumerate(present, start=1):
            g = float(np.interp(v, table[mode - 1, :, 0], table[mode - 1, :, 2])) + 0.005
            f = float(np.interp(v, table[mode - 1, :, 0], table[mode - 1, :, 3])) * 1.01
            rows += [float(i), float(v), float(index), f, g, 0.2, 0.003, float(TRACKS[mode - 1])]
        msg = Float64MultiArray(data=rows)
        msg.layout.dim = [MultiArrayDimension(label="estimate", size=len(present), stride=8 * len(present)),
                          MultiArrayDimension(label="time_s airspeed_m_s mode frequency_hz damping_g frequency_std_hz "
                                                    "damping_g_std track", size=8, stride=8)]
        pubs["estimates"].publish(msg)
    status = DiagnosticStatus(name="monitor/prediction/damping_extrapolation", message="test")
    vf = model.flutter_speed_m_s
    status.values = [KeyValue(key=k, value=v) for k, v in (
        ("airspeed_m_s", f"{airspeeds[-1]:.1f}"), ("predicted_flutter_m_s", f"{vf + 1.5:.2f}"),
        ("low_m_s", f"{vf - 4:.2f}"), ("high_m_s", f"{vf + 7:.2f}"), ("kind", "flutter"),
        ("based_on_m_s", ",".join(f"{v:.1f}" for v in airspeeds)))]
    pubs["predictions"].publish(DiagnosticArray(status=[status]))


def _page_tools(browser, probe, up):
    """(js, wait): evaluate a JavaScript expression in the page; wait for a condition while spinning the
    probe and checking that the rig is still up."""
    def js(expr):
        return browser.execute_script(f"return {expr};")

    def wait(cond, timeout_s, what):
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if cond():
                return
            probe.spin(0.2)
            assert up.poll() is None, up.stderr.read()[-2000:]
        raise AssertionError(f"{what}: not within {timeout_s} s")

    return js, wait


def _screenshot(browser, tmp_path: Path, name: str) -> Path:
    """Save the page (after a second for the last redraw) under the test's directory, and into
    ``$VSCL_RIG_SCREENSHOT_DIR`` when set."""
    time.sleep(1.0)
    shot = tmp_path / name
    assert browser.save_screenshot(str(shot))
    if os.environ.get("VSCL_RIG_SCREENSHOT_DIR"):
        Path(os.environ["VSCL_RIG_SCREENSHOT_DIR"]).mkdir(parents=True, exist_ok=True)
        shutil.copy2(shot, Path(os.environ["VSCL_RIG_SCREENSHOT_DIR"]) / name)
    return shot


def test_console_in_a_real_browser(rig_model, browser, tmp_path):
    from diagnostic_msgs.msg import DiagnosticArray
    from selenium.webdriver.common.by import By
    from std_msgs.msg import Float64MultiArray

    model_path, model = rig_model
    port = free_port()
    with held_ros_domain() as domain:
        env = ros_environment(domain)
        # lockstep (deterministic, normal scheduling: the same on a loaded machine), holding 150 m/s until
        # the page's set-point takes over
        profile = write_profile(tmp_path / "hold.yaml", 150.0, [{"hold": {"duration_s": 3600.0}}])
        # the probe joins before the rig, as the launcher starts its own observers first: a reader that
        # matched /tunnel/airspeed late once got no message of it in a whole CI run (docs/rig.md, restarts)
        probe = Probe(domain, ["/tunnel/airspeed", "/diagnostics"])
        up = subprocess.Popen([*VSCL_RIG, "up", "--model", str(model_path), "--lockstep", "--profile", str(profile),
                               "--console", str(port), "--json", "--quiet", "--timeout", "400",
                               "--log-dir", str(tmp_path / "logs")], cwd=REPO, env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            pubs = {"estimates": probe.node.create_publisher(Float64MultiArray, "/monitor/estimates", 10),
                    "predictions": probe.node.create_publisher(DiagnosticArray, "/monitor/predictions", 10)}
            assert probe.wait_for(lambda: probe.diag("console", "url") is not None, 120, {"up": up}), \
                "the console did not report"
            url = probe.diag("console", "url")
            assert url == f"http://127.0.0.1:{port}/"
            browser.get(url)
            assert "flutter-test console" in browser.title

            js, wait = _page_tools(browser, probe, up)

            wait(lambda: js("window.vsclConsole.samples.tip") > 50 and js("window.vsclConsole.samples.airspeed") > 5,
                 120, "live strip-chart data")
            wait(lambda: js("window.vsclConsole.state.running") is True, 30, "rig state 'running'")
            assert js("window.vsclConsole.model.pk_curves.length") == model.n_modes
            _publish_monitor(probe.node, pubs, model, [150.0, 160.0, 170.0, 180.0, 190.0])
            wait(lambda: int(browser.find_element(By.ID, "chart-vg").get_attribute("data-points") or 0) >= 9,
                 30, "estimates as points on the V-g plot")
            # coloured by the monitor's tracked mode: two series, though the per-update index took 1 and 2
            assert browser.find_element(By.ID, "chart-vg").get_attribute("data-tracks") == ",".join(map(str, TRACKS))
            wait(lambda: "m/s [" in browser.find_element(By.ID, "prediction").text, 30, "the predicted flutter speed")
            assert browser.find_element(By.ID, "controller").text == "controller on"

            wait(lambda: len(probe.messages["/tunnel/airspeed"]) > 0, 30, "the probe's first /tunnel/airspeed")
            before = max(m.vector.x for m in probe.messages["/tunnel/airspeed"])
            field = browser.find_element(By.ID, "setpoint")
            field.clear()
            field.send_keys("165")
            browser.find_element(By.ID, "setpoint-send").click()
            wait(lambda: probe.diag("tunnel", "setpoint_m_s") == "165.0", 30, "the tunnel taking the set-point")
            wait(lambda: probe.messages["/tunnel/airspeed"][-1].vector.x > before + 1.0, 60,
                 "/tunnel/airspeed rising towards the set-point")
            after = probe.messages["/tunnel/airspeed"][-1].vector.x
            assert "sent: /tunnel/airspeed_setpoint 165" in browser.find_element(By.ID, "ack").text
            browser.find_element(By.ID, "ctrl-off").click()  # /controller/enable false -> the controller
            wait(lambda: probe.diag("controller", "enabled") == "false", 30, "the controller switched off")
            wait(lambda: browser.find_element(By.ID, "controller").text == "controller off", 30,
                 "the page showing the controller off")
            shot = _screenshot(browser, tmp_path, "console.png")
            print(f"\nconsole screenshot: {shot}; airspeed {before:.2f} -> {after:.2f} m/s after the set-point "
                  f"165 m/s; page samples {js('JSON.stringify(window.vsclConsole.samples)')}")
            assert shot.stat().st_size > 10000
        finally:
            probe.close()
            stop_process(up, sigint_wait_s=15)


@pytest.mark.slow
def test_console_shows_the_live_monitor_identifying_from_data(rig_model, browser, tmp_path):
    """The console during a real flutter test: the monitor node identifies the modes from the measured
    signals (tip displacement and AFC sensor voltage; the plant's default excitation: a 1 mm initial
    flutter-mode tip displacement and 1 N rms white tip-force noise) while the tunnel ramps bkwd1 open
    loop from 150 m/s with envelope protection; the page shows the estimates as points on the V-g plot
    and the monitor's predicted flutter speed. This screenshot is the README's (docs/console.png)."""
    from selenium.webdriver.common.by import By

    model_path, model = rig_model
    port = free_port()
    with held_ros_domain() as domain:
        env = ros_environment(domain)
        probe = Probe(domain, ["/diagnostics", "/monitor/estimates"])  # before the rig (see the test above)
        up = subprocess.Popen([*VSCL_RIG, "up", "--model", str(model_path), "--lockstep", "--open-loop",
                               "--allow-open-loop-above-flutter",
                               "--monitor", "--envelope-protection", "--console", str(port), "--json", "--quiet",
                               "--timeout", "900", "--log-dir", str(tmp_path / "logs")], cwd=REPO, env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            assert probe.wait_for(lambda: probe.diag("console", "url") is not None, 120, {"up": up}), \
                "the console did not report"
            browser.get(probe.diag("console", "url"))

            js, wait = _page_tools(browser, probe, up)

            # the monitor's own estimates reach the page (counted on the topic and on the page)
            wait(lambda: len(probe.messages["/monitor/estimates"]) >= 12 and js("window.vsclConsole.estimates.length")
                 >= 12, 600, "the monitor's estimates on the page")
            wait(lambda: "m/s [" in browser.find_element(By.ID, "prediction").text, 600,
                 "a predicted flutter speed from the monitor")
            points = int(browser.find_element(By.ID, "chart-vg").get_attribute("data-points") or 0)
            assert points >= 12
            # one series (colour) per tracked mode of the monitor, the tracks of the estimates on the page
            page_tracks = sorted(set(js("window.vsclConsole.estimates.map(e => e.track)")))
            shown = browser.find_element(By.ID, "chart-vg").get_attribute("data-tracks")
            assert shown == ",".join(map(str, page_tracks))
            airspeeds = [v for v in js("window.vsclConsole.estimates.map(e => e.airspeed_m_s)")]
            assert max(airspeeds) < model.flutter_speed_m_s  # identified on the way up, below the flutter speed
            prediction = browser.find_element(By.ID, "prediction").text
            shot = _screenshot(browser, tmp_path, "console_monitor.png")
            print(f"\nconsole screenshot: {shot}; {points} estimate points from "
                  f"{min(airspeeds):.1f} to {max(airspeeds):.1f} m/s; prediction on the page: {prediction}; "
                  f"p-k flutter speed of the model {model.flutter_speed_m_s:.2f} m/s")
        finally:
            probe.close()
            stop_process(up, sigint_wait_s=15)
