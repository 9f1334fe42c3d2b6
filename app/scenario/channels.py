"""Output channel names (README, Channels): the contract every format uses."""

from dataclasses import dataclass


@dataclass(frozen=True)
class Channel:
    name: str
    unit: str
    description: str
    # Vibration channels are low-pass filtered before decimation, as a DAQ's anti-aliasing filter
    # would; kinematic channels (speed, load, released deformation) are sampled as they are, so a
    # rectangular released deformation stays rectangular.
    anti_aliased: bool


BEARING_CHANNELS: tuple[Channel, ...] = (
    Channel("omega", "rad/s", "shaft angular speed at the bearing", False),
    Channel("load", "N", "radial load applied to the shaft (negative = downward)", False),
    Channel("acc_x", "m/s^2", "relative acceleration of shaft against pedestal, x", True),
    Channel("acc_y", "m/s^2", "relative acceleration of shaft against pedestal, y", True),
    Channel("acc_pedestal_x", "m/s^2", "absolute pedestal (outer ring housing) acceleration, x", True),
    Channel("acc_pedestal_y", "m/s^2", "absolute pedestal (outer ring housing) acceleration, y", True),
    Channel("acc_sensor", "m/s^2", "resonator acceleration (housing accelerometer)", True),
    Channel("xs", "m", "shaft (inner ring) displacement, x", True),
    Channel("ys", "m", "shaft (inner ring) displacement, y", True),
    Channel("xp", "m", "pedestal (outer ring) displacement, x", True),
    Channel("yp", "m", "pedestal (outer ring) displacement, y", True),
    Channel("yb", "m", "resonator displacement, y", True),
    Channel("fx", "N", "total contact force, x", True),
    Channel("fy", "N", "total contact force, y", True),
)

# Drive and loading channels, recorded in operation.mode "bench" only (slow control signals,
# sampled as they are).
BENCH_CHANNELS: tuple[Channel, ...] = (
    Channel("motor_current", "A", "DC motor armature current", False),
    Channel("motor_voltage", "V", "DC motor terminal voltage (speed controller output, limited)", False),
    Channel("motor_speed", "rad/s", "DC motor angular speed", False),
    Channel("shaft_torque", "N m", "torque in the torsional shaft between motor and bearing", False),
    Channel("speed_command", "rad/s", "speed set-point of the speed controller", False),
    Channel("valve_current", "A", "servo valve current (load controller output, limited, amplified)", False),
    Channel("valve_flow", "m^3/s", "servo valve output flow", False),
    Channel("cylinder_pressure", "Pa", "load pressure P_L of the cylinder", False),
    Channel("piston_position", "m", "cylinder piston displacement (along y)", False),
    Channel("piston_velocity", "m/s", "cylinder piston velocity", False),
    Channel("load_command", "N", "load set-point of the load controller", False),
)
DEFAULT_BENCH_OUTPUTS: tuple[str, ...] = ("motor_current", "motor_voltage", "motor_speed")

PER_BALL_PREFIXES: dict[str, Channel] = {
    "ball_release_": Channel("ball_release_{j}", "m", "deformation released by defects at ball j", False),
    # Sampled, not filtered: a low-pass filter rings around the jumps of a spall and would show
    # negative contact forces.  At a decimation factor above 1 it aliases what lies above Nyquist.
    "ball_force_": Channel("ball_force_{j}", "N", "Hertz contact force of ball j (sampled at the output "
                           "instants, not anti-aliased, so never negative)", False),
}

DEFAULT_OUTPUTS: tuple[str, ...] = tuple(c.name for c in BEARING_CHANNELS)


def per_ball_channel(name: str) -> tuple[str, int] | None:
    """Split ``ball_force_3`` into ``("ball_force_", 3)``; ``None`` if it is not a per-ball name."""
    for prefix in PER_BALL_PREFIXES:
        if name.startswith(prefix) and name[len(prefix):].isdigit():
            return prefix, int(name[len(prefix):])
    return None


def describe_channel(name: str) -> Channel:
    """Return the channel description for any valid channel name (``KeyError`` otherwise)."""
    if name == "time":
        return Channel("time", "s", "sample time", False)
    for channel in BEARING_CHANNELS + BENCH_CHANNELS:
        if channel.name == name:
            return channel
    split = per_ball_channel(name)
    if split is None:
        raise KeyError(name)
    template = PER_BALL_PREFIXES[split[0]]
    return Channel(name, template.unit, template.description.replace("{j}", str(split[1])), template.anti_aliased)
