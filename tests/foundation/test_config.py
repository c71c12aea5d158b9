"""Configuration: defaults < file < --set, and one-line errors naming key and file."""

from dataclasses import dataclass

import pytest

from protocol.errors import ConfigError
from runtime.config import load_config, param, parse_override
from runtime.service import BusConfig


@dataclass
class Mpc:
    omega: float = param(6.68, unit="1/s", gt=0.0)
    horizon_steps: int = param(16, ge=1, le=100)
    solver: str = param("piqp", choices=("piqp", "osqp"))


@dataclass
class Daemon:
    mpc: Mpc = param(default_factory=Mpc)
    bus: BusConfig = param(default_factory=BusConfig)
    box: tuple[float, float, float] = param((0.05, 0.05, 0.05), unit="m")
    enabled: bool = True


def write(tmp_path, text):
    path = tmp_path / "daemon.toml"
    path.write_text(text)
    return path


def test_precedence_defaults_file_override(tmp_path):
    assert load_config(Daemon).mpc.omega == 6.68
    path = write(tmp_path, "[mpc]\nomega = 7.0\nhorizon_steps = 20\n")
    from_file = load_config(Daemon, path)
    assert (from_file.mpc.omega, from_file.mpc.horizon_steps) == (7.0, 20)
    both = load_config(Daemon, path, ["mpc.omega=8", "bus.robot=nao2", "box=[0.04,0.04,0.03]"])
    assert both.mpc.omega == 8.0 and both.mpc.horizon_steps == 20
    assert both.bus.robot == "nao2" and both.box == (0.04, 0.04, 0.03)


@pytest.mark.parametrize(("text", "needle"), [
    ("[mpc]\nomgea = 7.0\n", "mpc.omgea: unknown key"),
    ("[mpc]\nomega = 'fast'\n", "mpc.omega: must be a number"),
    ("[mpc]\nomega = -1.0\n", "mpc.omega: must be > 0.0"),
    ("[mpc]\nhorizon_steps = 2.5\n", "mpc.horizon_steps: must be an integer"),
    ("[mpc]\nsolver = 'qpoases'\n", "mpc.solver: must be one of"),
    ("enabled = 1\n", "enabled: must be true or false"),
    ("box = [0.1, 0.1]\n", "box: must have 3 items"),
    ("[bus]\nlisten = ['127.0.0.1:7447']\n", "listen: bad endpoint"),
    ("[mpc\n", "not valid TOML"),
])
def test_bad_file_is_one_line_error_naming_key_and_file(tmp_path, text, needle):
    path = write(tmp_path, text)
    with pytest.raises(ConfigError) as info:
        load_config(Daemon, path)
    message = str(info.value)
    assert needle in message
    assert str(path) in message
    assert "\n" not in message


def test_bad_override_names_the_key():
    with pytest.raises(ConfigError, match=r"--set: mpc.omega: must be > 0.0"):
        load_config(Daemon, None, ["mpc.omega=0"])
    with pytest.raises(ConfigError, match="expected key=value"):
        parse_override("mpc.omega")


def test_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="no such file"):
        load_config(Daemon, tmp_path / "absent.toml")


@dataclass
class Window:
    """A section with a rule across its keys and an optional key of two types."""

    low: float = param(0.0, unit="m")
    high: float = param(1.0, unit="m")
    label: int | str | None = None

    def validate(self) -> None:
        if self.high <= self.low:
            raise ConfigError(f"must be > low ({self.low} m), got {self.high} m", field="high")


@dataclass
class Outer:
    window: Window = param(default_factory=Window)


def test_a_rule_across_keys_names_the_key_within_the_file(tmp_path):
    path = write(tmp_path, "[window]\nlow = 2.0\n")
    with pytest.raises(ConfigError) as info:
        load_config(Outer, path)
    assert info.value.field == "window.high" and info.value.source == str(path)
    assert str(info.value) == f"{path}: window.high: must be > low (2.0 m), got 1.0 m"


def test_a_value_of_no_allowed_type_says_why_each_type_refused_it(tmp_path):
    path = write(tmp_path, "[window]\nlabel = 1.5\n")
    with pytest.raises(ConfigError) as info:
        load_config(Outer, path)
    assert info.value.field == "window.label"
    assert "as int: must be an integer" in str(info.value)
    assert "as str: must be a string" in str(info.value)


@dataclass
class Refers:
    """A section that reads another file when it is built (as the gait's capability file)."""

    other: str = "other.toml"
    threads: int = 1

    def __post_init__(self) -> None:
        if self.threads < 0:  # a rule of this table, naming its key
            raise ConfigError(f"must be >= 0, got {self.threads}", field="threads")
        load_config(Outer, self.other)  # errors name the other file and its key


@dataclass
class Referring:
    refers: Refers = param(default_factory=lambda: Refers("/nonexistent.toml"))


def test_an_error_while_building_a_table_names_the_key_and_the_file_it_is_in(tmp_path):
    other = write(tmp_path, "[window]\nlow = 2.0\n")
    path = tmp_path / "main.toml"
    path.write_text(f'[refers]\nother = "{other}"\nthreads = -1\n')
    with pytest.raises(ConfigError) as info:  # this file's key, named once
        load_config(Referring, path)
    assert info.value.field == "refers.threads"
    assert str(info.value) == f"{path}: refers.threads: must be >= 0, got -1"
    path.write_text(f'[refers]\nother = "{other}"\n')
    with pytest.raises(ConfigError) as info:  # the other file's key, under the key naming it
        load_config(Referring, path)
    assert info.value.field == "refers"
    assert str(info.value) == (f"{path}: refers: {other}: window.high: must be > low (2.0 m), "
                               "got 1.0 m")
