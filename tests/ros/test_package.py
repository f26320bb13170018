"""The ROS package itself: package.xml, setup.cfg, a real colcon build, data lookup, launch file.

The colcon builds go into tmp_path (never into the checkout) with the .venv's colcon, exactly as
a ROS user would build the workspace, and the installed executables are run from the install.
"""
from __future__ import annotations

import ast
import configparser
import os
import shutil
import subprocess
import sys
import types
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from rope_sim import paths

REPO = Path(__file__).resolve().parents[2]
PKG = REPO / "src" / "rope_sim"
PY_VER = f"python{sys.version_info.major}.{sys.version_info.minor}"

EXECUTABLES = {
    "sim": "rope_sim.sim:main",
    "teleop_keyboard": "rope_sim.teleop_keyboard:main",
    "scenario": "rope_sim.scenario:main",
    "replay": "rope_sim.replay:main",
    "bench": "rope_sim.bench:main",
}
ROS_EXEC_DEPENDS = {
    "rclpy", "std_msgs", "std_srvs", "geometry_msgs", "nav_msgs", "sensor_msgs",
    "visualization_msgs", "diagnostic_msgs", "rosgraph_msgs", "rcl_interfaces",
    "builtin_interfaces", "launch", "launch_ros",
}
PY_EXEC_DEPENDS = {
    "python3-numpy", "python3-scipy", "python3-yaml", "python3-pymunk-pip", "python3-rerun-sdk-pip",
}
TEST_DEPENDS = {"ament_flake8", "ament_pep257", "python3-pytest"}
DATA_PATTERNS = {"config": ["*.yaml"], "levels": ["*.tmx", "*.tsx", "*.png"], "scenarios": ["*.yaml"]}


def _module_file(module: str) -> Path:
    """The source of a module or package (its __init__.py)."""
    base = PKG / Path(*module.split("."))
    return base / "__init__.py" if base.is_dir() else base.with_suffix(".py")


def _module_missing(module: str) -> bool:
    return not _module_file(module).is_file()


def _colcon() -> str:
    venv_colcon = Path(sys.prefix) / "bin" / "colcon"
    found = str(venv_colcon) if venv_colcon.is_file() else shutil.which("colcon")
    if not found:
        pytest.fail("colcon not found: run `bash tools/setup.sh`", pytrace=False)
    return found


def _colcon_build(workspace: Path, *extra: str) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    # The build must not see the checkout's editable install through PYTHONPATH.
    env.pop("PYTHONPATH", None)
    cmd = [
        _colcon(), "--log-base", str(workspace / "log"), "build",
        "--base-paths", str(REPO / "src"),
        "--build-base", str(workspace / "build"),
        "--install-base", str(workspace / "install"),
        "--metas", str(REPO / "colcon.meta"),
        "--event-handlers", "console_direct-",
        *extra,
    ]
    return subprocess.run(cmd, cwd=workspace, env=env, capture_output=True, text=True, timeout=600)


def _data_files(kind: str) -> list[Path]:
    root = REPO / kind
    return sorted(p for pat in DATA_PATTERNS[kind] for p in root.rglob(pat) if p.is_file())


@pytest.fixture(scope="module")
def colcon_ws(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A workspace in tmp built from the checkout's src/ with a plain (copying) install."""
    ws = tmp_path_factory.mktemp("colcon_ws")
    result = _colcon_build(ws)
    assert result.returncode == 0, f"colcon build failed:\n{result.stdout}\n{result.stderr}"
    return ws


def _sourced(ws: Path, command: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    """Run ``command`` in bash after ``source install/setup.bash``, as a ROS user would."""
    env = dict(env or os.environ)
    env.pop("PYTHONPATH", None)
    env.pop("AMENT_PREFIX_PATH", None)
    env.pop("ROPE_SIM_DATA_DIR", None)
    script = f"source {ws / 'install' / 'setup.bash'} && {command}"
    return subprocess.run(["bash", "-c", script], cwd=ws, env=env, capture_output=True, text=True,
                          timeout=300, stdin=subprocess.DEVNULL)


# --- package.xml and setup.cfg ------------------------------------------------------------------

def test_package_xml_declares_the_package_and_its_dependencies():
    root = ET.parse(PKG / "package.xml").getroot()
    assert root.tag == "package" and root.get("format") == "3"
    assert root.findtext("name") == "rope_sim"
    assert root.findtext("license") == "Apache-2.0"
    assert root.find("maintainer").get("email")
    assert root.findtext("export/build_type") == "ament_python"
    assert "ament_python" in {e.text for e in root.iter("buildtool_depend")}
    exec_depends = {e.text for e in root.iter("exec_depend")}
    assert ROS_EXEC_DEPENDS | PY_EXEC_DEPENDS <= exec_depends, (ROS_EXEC_DEPENDS | PY_EXEC_DEPENDS) - exec_depends
    test_depends = {e.text for e in root.iter("test_depend")}
    assert TEST_DEPENDS <= test_depends


def test_package_xml_version_matches_setup_py_and_module():
    import rope_sim

    version = ET.parse(PKG / "package.xml").getroot().findtext("version")
    setup_src = (PKG / "setup.py").read_text()
    assert f"version='{version}'" in setup_src
    assert rope_sim.__version__ == version


def test_setup_cfg_puts_scripts_where_ros2_run_looks():
    cfg = configparser.ConfigParser(interpolation=None)
    cfg.read(PKG / "setup.cfg")
    assert cfg.get("develop", "script_dir") == "$base/lib/rope_sim"
    assert cfg.get("install", "install_scripts") == "$base/lib/rope_sim"


def test_data_links_point_at_the_repository_folders():
    # setup.py installs config/, levels/, scenarios/ through these committed symlinks.
    for kind in DATA_PATTERNS:
        link = PKG / kind
        assert link.is_symlink(), f"{link} must be a symlink to ../../{kind}"
        assert os.readlink(link) == f"../../{kind}"
        assert link.resolve() == (REPO / kind).resolve()


def test_colcon_reads_the_workspace_colcon_meta():
    # colcon picks up ./colcon.meta when run from the repository root.
    result = subprocess.run([_colcon(), "--log-base", os.devnull, "info", "rope_sim"], cwd=REPO,
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert "type: ros.ament_python" in result.stdout
    assert "pytest-args:" in result.stdout


# --- colcon build ----------------------------------------------------------------------------

def test_colcon_build_installs_executables_and_share_data(colcon_ws: Path):
    prefix = colcon_ws / "install" / "rope_sim"
    for exe in EXECUTABLES:
        path = prefix / "lib" / "rope_sim" / exe
        assert path.is_file() and os.access(path, os.X_OK), f"missing executable {path}"
    share = prefix / "share" / "rope_sim"
    assert (share / "package.xml").is_file()
    assert (share / "launch" / "rope_sim.launch.py").is_file()
    assert (share / "config" / "rope_sim.yaml").is_file(), "the launch file's default params_file"
    assert (prefix / "share" / "ament_index" / "resource_index" / "packages" / "rope_sim").is_file()
    site = prefix / "lib" / PY_VER / "site-packages"
    assert (site / "rope_sim" / "paths.py").is_file()
    assert not (site / "tests").exists()
    for kind in DATA_PATTERNS:
        files = _data_files(kind)
        if kind != "scenarios":  # a level and the parameter file are always shipped
            assert files, f"the repository has no {kind} files to install"
        for f in files:
            installed = share / kind / f.relative_to(REPO / kind)
            assert installed.is_file() and not installed.is_symlink(), f"not installed: {installed}"
            assert installed.read_bytes() == f.read_bytes()


def test_colcon_install_registers_the_console_scripts(colcon_ws: Path):
    site = colcon_ws / "install" / "rope_sim" / "lib" / PY_VER / "site-packages"
    entry_points = list(site.glob("rope_sim-*-info/entry_points.txt"))
    assert entry_points, f"no entry_points.txt under {site}"
    cfg = configparser.ConfigParser()
    cfg.read(entry_points[0])
    assert dict(cfg.items("console_scripts")) == EXECUTABLES


def test_installed_package_finds_its_share_data(colcon_ws: Path):
    # From the install, the data comes from share/rope_sim, found through the sourced ament index.
    probe = "from rope_sim import paths; print(paths.__file__); print(paths.repo_or_share_dir('levels'))"
    result = _sourced(colcon_ws, f"{sys.executable} -c \"{probe}\"")
    assert result.returncode == 0, result.stderr
    module_file, levels = result.stdout.split()[-2:]
    install = colcon_ws / "install" / "rope_sim"
    assert Path(module_file).is_relative_to(install), module_file
    assert Path(levels) == install / "share" / "rope_sim" / "levels"


def test_installed_package_ships_the_loopback_dds_profile(colcon_ws: Path):
    probe = ("from rope_sim.adapters import ros_env; p = ros_env.PROFILE_PATH; "
             "print(p); print(p.is_file())")
    result = _sourced(colcon_ws, f"{sys.executable} -c \"{probe}\"")
    assert result.returncode == 0, result.stderr
    path, exists = result.stdout.split()[-2:]
    assert Path(path).is_relative_to(colcon_ws / "install" / "rope_sim"), path
    assert exists == "True"
    from rope_sim.adapters.ros_env import PROFILE_PATH

    assert Path(path).read_bytes() == PROFILE_PATH.read_bytes()


def test_installed_package_finds_its_share_data_without_sourcing(colcon_ws: Path):
    install = colcon_ws / "install" / "rope_sim"
    env = {k: v for k, v in os.environ.items() if k not in ("AMENT_PREFIX_PATH", "ROPE_SIM_DATA_DIR")}
    env["PYTHONPATH"] = str(install / "lib" / PY_VER / "site-packages")
    probe = "from rope_sim import paths; print(paths.repo_or_share_dir('levels'))"
    result = subprocess.run([sys.executable, "-c", probe], cwd=colcon_ws, env=env,
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert Path(result.stdout.split()[-1]) == install / "share" / "rope_sim" / "levels"


def test_installed_scenario_executable_prints_usage(colcon_ws: Path):
    exe = colcon_ws / "install" / "rope_sim" / "lib" / "rope_sim" / "scenario"
    result = _sourced(colcon_ws, f"{exe} --help")
    assert result.returncode == 0, f"{result.stdout}\n{result.stderr}"
    assert "usage:" in result.stdout.lower()


@pytest.mark.parametrize("exe", sorted(EXECUTABLES))
def test_entry_point_modules_exist(exe: str):
    module, func = EXECUTABLES[exe].split(":")
    assert not _module_missing(module), f"console script '{exe}' names a missing module {module}"
    tree = ast.parse(_module_file(module).read_text())
    names = {n.name for n in tree.body if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef))}
    names |= {t.id for n in tree.body if isinstance(n, ast.Assign) for t in n.targets
              if isinstance(t, ast.Name)}
    names |= {a.asname or a.name for n in tree.body if isinstance(n, ast.ImportFrom) for a in n.names}
    assert func in names, f"{module} defines no top-level {func}()"


def test_colcon_symlink_install_links_back_to_the_checkout(tmp_path: Path):
    result = _colcon_build(tmp_path, "--symlink-install")
    assert result.returncode == 0, f"{result.stdout}\n{result.stderr}"
    share = tmp_path / "install" / "rope_sim" / "share" / "rope_sim"
    for kind in DATA_PATTERNS:
        for f in _data_files(kind):
            installed = share / kind / f.relative_to(REPO / kind)
            assert installed.resolve() == f.resolve(), installed
    assert (tmp_path / "install" / "rope_sim" / "lib" / "rope_sim" / "scenario").is_file()


# --- data lookup (rope_sim.paths) -----------------------------------------------------------

def test_checkout_data_dirs_are_the_repository_folders():
    for kind in ("levels", "config", "scenarios"):
        assert paths.repo_or_share_dir(kind) == REPO / kind


def test_find_level_finds_the_default_level():
    assert paths.find_level("default.tmx") == (REPO / "levels" / "default.tmx").resolve()
    assert paths.find_level("default") == (REPO / "levels" / "default.tmx").resolve()
    assert "default.tmx" in paths.list_levels()


def test_find_level_accepts_names_and_paths(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    (tmp_path / "levels").mkdir()
    (tmp_path / "levels" / "a.tmx").write_text("<map/>")
    elsewhere = tmp_path / "elsewhere.tmx"
    elsewhere.write_text("<map/>")
    monkeypatch.setenv("ROPE_SIM_DATA_DIR", str(tmp_path))
    assert paths.repo_or_share_dir("levels") == tmp_path / "levels"
    assert paths.find_level("a.tmx") == (tmp_path / "levels" / "a.tmx").resolve()
    assert paths.find_level("a") == (tmp_path / "levels" / "a.tmx").resolve()
    assert paths.find_level(str(elsewhere)) == elsewhere.resolve()
    assert paths.find_level(elsewhere) == elsewhere.resolve()
    with pytest.raises(FileNotFoundError, match=r"a\.tmx"):  # the message lists what exists
        paths.find_level("missing")
    with pytest.raises(FileNotFoundError):
        paths.repo_or_share_dir("config")  # ROPE_SIM_DATA_DIR has no config/
    with pytest.raises(ValueError):
        paths.repo_or_share_dir("bogus")


def test_one_level_rule_for_sim_scenarios_and_replay(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    from rope_sim.adapters.ros.sim_core import resolve_level
    from rope_sim.core.scenario import ScenarioError, parse_scenario

    default = (REPO / "levels" / "default.tmx").resolve()
    (tmp_path / "maps").mkdir()
    mine = tmp_path / "maps" / "mine.tmx"
    mine.write_bytes(default.read_bytes())
    scenario = str(tmp_path / "s.yaml")
    # A name: the shipped level, for all of them.
    assert paths.find_level("default", relative_to=tmp_path) == default
    assert parse_scenario({"level": "default", "duration": 1}, scenario).level_path == str(default)
    assert Path(resolve_level("default").path).resolve() == default
    # A relative path: to the scenario's folder in a scenario, to the current folder elsewhere.
    assert parse_scenario({"level": "maps/mine.tmx", "duration": 1}, scenario).level_path == str(mine)
    monkeypatch.chdir(tmp_path)
    assert paths.find_level("maps/mine.tmx") == mine
    assert Path(resolve_level("maps/mine.tmx").path).resolve() == mine
    elsewhere = tmp_path / "other"
    elsewhere.mkdir()
    with pytest.raises(ScenarioError, match="field 'level'.*no such file"):
        parse_scenario({"level": "maps/mine.tmx", "duration": 1}, str(elsewhere / "s.yaml"))
    # A path is only that file, never a shipped level of the same name; a folder is no level.
    with pytest.raises(FileNotFoundError, match="no such file"):
        paths.find_level("nowhere/default.tmx")
    with pytest.raises(FileNotFoundError, match="not a file"):
        paths.find_level("maps")
    with pytest.raises(ValueError, match="no such file"):
        resolve_level("nowhere/default.tmx")
    with pytest.raises(FileNotFoundError, match="empty"):
        paths.find_level("  ")


# --- launch file ----------------------------------------------------------------------------

class _Recorder:
    """Stand-in for a launch class: records its constructor arguments."""

    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


def _fake_launch_modules() -> dict[str, types.ModuleType]:
    def module(name: str, **attrs) -> types.ModuleType:
        mod = types.ModuleType(name)
        mod.__dict__.update(attrs)
        return mod

    def cls(name: str):
        return type(name, (_Recorder,), {})

    return {
        "launch": module("launch", LaunchDescription=cls("LaunchDescription")),
        "launch.actions": module("launch.actions", DeclareLaunchArgument=cls("DeclareLaunchArgument"),
                                 LogInfo=cls("LogInfo")),
        "launch.conditions": module("launch.conditions", IfCondition=cls("IfCondition"),
                                    UnlessCondition=cls("UnlessCondition")),
        "launch.substitutions": module("launch.substitutions",
                                       LaunchConfiguration=cls("LaunchConfiguration"),
                                       PathJoinSubstitution=cls("PathJoinSubstitution")),
        "launch_ros": module("launch_ros"),
        "launch_ros.actions": module("launch_ros.actions", Node=cls("Node")),
        "launch_ros.substitutions": module("launch_ros.substitutions",
                                           FindPackageShare=cls("FindPackageShare")),
    }


def test_launch_file_starts_sim_with_params_file_and_level(monkeypatch: pytest.MonkeyPatch):
    launch_file = PKG / "launch" / "rope_sim.launch.py"
    try:
        import launch_ros  # noqa: F401  (real ROS installs: use the real API)
        real = True
    except ImportError:
        real = False
        for name, mod in _fake_launch_modules().items():
            monkeypatch.setitem(sys.modules, name, mod)
    namespace: dict = {"__file__": str(launch_file), "__name__": "rope_sim_launch"}
    exec(compile(launch_file.read_text(), str(launch_file), "exec"), namespace)
    description = namespace["generate_launch_description"]()
    if real:  # pragma: no cover - only where ROS launch is installed
        from launch.actions import DeclareLaunchArgument
        from launch_ros.actions import Node

        entities = description.entities
        declared = {e.name for e in entities if isinstance(e, DeclareLaunchArgument)}
        assert {"params_file", "level", "teleop", "teleop_prefix"} <= declared
        assert any(isinstance(e, Node) for e in entities)
        return
    (entities,) = description.args
    declared = {e.args[0]: e.kwargs for e in entities if type(e).__name__ == "DeclareLaunchArgument"}
    assert {"params_file", "level", "teleop", "teleop_prefix"} <= set(declared)
    assert declared["level"]["default_value"] == "default.tmx"
    share_path = declared["params_file"]["default_value"].args[0]
    assert share_path[0].args == ("rope_sim",) and share_path[1:] == ["config", "rope_sim.yaml"]
    nodes = {e.kwargs["executable"]: e.kwargs for e in entities if type(e).__name__ == "Node"}
    assert set(nodes) == {"sim", "teleop_keyboard"}
    assert all(n["package"] == "rope_sim" for n in nodes.values())
    params = nodes["sim"]["parameters"]
    assert params[0].args == ("params_file",)
    assert params[1]["level"].args == ("level",)
    assert "name" not in nodes["sim"]
    assert nodes["teleop_keyboard"]["prefix"].args == ("teleop_prefix",)
    infos = [e for e in entities if type(e).__name__ == "LogInfo"]
    assert any("ros2 run rope_sim teleop_keyboard" in e.kwargs["msg"] for e in infos)
