"""``svmpc value --devices N`` and the multi-host launch options, settled before JAX starts.

JAX reads XLA_FLAGS (the CPU's host device count) and needs
``jax.distributed.initialize`` before its backends start, and loading a
scenario starts them; so the device count (the option, else the file's
``[value] devices``) is read and the process set up first.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Optional

import typer

from svmpc.config.limits import MAX_VALUE_PROCESSES, check_range, check_value_devices
from svmpc.errors import ConfigError

PANEL = "Devices (docs/scale.md)"


def devices_option() -> Any:
    return typer.Option(None, "--devices", rich_help_panel=PANEL, help="Devices to shard the grid solve over "
                        "(\\[value] devices, else 1).")


def coordinator_option() -> Any:
    return typer.Option(None, "--coordinator", envvar="SVMPC_COORDINATOR", rich_help_panel=PANEL,
                        help="HOST:PORT of process 0 of a multi-host solve.")


def processes_option() -> Any:
    return typer.Option(1, "--num-processes", envvar="SVMPC_NUM_PROCESSES", rich_help_panel=PANEL,
                        show_default=False, help="Processes of a multi-host solve (one a host; default 1).")


def process_id_option() -> Any:
    return typer.Option(0, "--process-id", envvar="SVMPC_PROCESS_ID", rich_help_panel=PANEL,
                        show_default=False, help="This process's index in [0, --num-processes) (default 0).")


def _file_devices(scenario: Path) -> int:
    """``[value] devices`` of a scenario file, read ahead of the full parse (1 when absent or malformed:
    the parse then reports a malformed one)."""
    from svmpc.config.input_files import parse_toml_text, read_text_file
    from svmpc.config.limits import MAX_SCENARIO_FILE_BYTES, MAX_VALUE_DEVICES

    try:
        data = parse_toml_text(read_text_file(scenario, "scenario file", MAX_SCENARIO_FILE_BYTES, ConfigError),
                               str(scenario), ConfigError)
    except ConfigError:
        return 1
    table = data.get("value", {})
    devices = table.get("devices", 1) if isinstance(table, dict) else 1
    fits = isinstance(devices, int) and not isinstance(devices, bool) and 1 <= devices <= MAX_VALUE_DEVICES
    return devices if fits else 1


def prepare_devices(scenario: Path, devices: Optional[int], coordinator: Optional[str], processes: int,
                    process_id: int) -> int:
    """The solve's device count, with XLA asked for enough CPU devices and jax.distributed started."""
    from svmpc.safety.grid_sharding import request_host_devices, start_distributed

    check_range(processes, "--num-processes", 1, MAX_VALUE_PROCESSES)
    check_range(process_id, "--process-id", 0, processes - 1)
    count = _file_devices(scenario) if devices is None else check_value_devices(devices)
    if processes > 1 or coordinator is not None:
        if coordinator is None or processes < 2:
            raise ConfigError("a multi-process solve needs --coordinator HOST:PORT and --num-processes >= 2")
        if count % processes:
            raise ConfigError(f"--devices {count} is not a whole number of devices for each of the {processes} "
                              f"processes")
        request_host_devices(count // processes)
        start_distributed(coordinator, processes, process_id)
    else:
        request_host_devices(count)
    return count
