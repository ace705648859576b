"""Built-in sensor sources and the ``hipkin simulate`` command.

This module only registers them (``"module:Class"`` factories, and a command whose body imports the
simulator when it runs); nothing heavy is imported when plugins are listed.
"""

from __future__ import annotations

from hipkin_core.hookspecs import hookimpl


@hookimpl
def register_stages(register) -> None:
    register(
        "sensor",
        "replay",
        "hipkin_plugins.sensors.replay:ReplaySource",
        summary="Replays a recorded session file (path=...); paced to real time or as fast as possible, optional loop",
    )
    register(
        "sensor",
        "simulated",
        "hipkin_plugins.sensors.simulated:SimulatedSource",
        summary="A simulated subject (AB or SK) walking the train/validation protocol: the embedded default",
    )
    register(
        "sensor",
        "icm20948",
        "hipkin_plugins.sensors.icm20948:Icm20948Source",
        summary="The suit: three ICM-20948 IMUs over I2C (smbus2), laid out by a suit TOML file (suit=...)",
        requires=("smbus2",),
        install="pip install 'hipkin[runtime]'",
    )
    register(
        "sensor",
        "icm20948-emulated",
        "hipkin_plugins.sensors.icm20948_emulated:EmulatedIcm20948Source",
        summary="The icm20948 driver on a register-level emulator serving a simulated walk (no hardware)",
    )


@hookimpl
def register_commands(register) -> None:
    register("simulate", "hipkin_plugins.sensors.commands:simulate")
