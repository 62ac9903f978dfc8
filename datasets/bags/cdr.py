"""Records straight to CDR bytes, for the record types a mission writes by the million.

`BagWriter` used to build a rosbags message object for every record (`convert.to_ros`)
and then serialise it (`Typestore.serialize_cdr`): about 20 us a message, most of it in
building the nested message objects. `CdrEncoder.encode` packs the same bytes with one
precompiled `struct.Struct` per message layout (a layout is fixed by the record type and
its strings' and sequences' lengths, so a mission uses a handful), about 2 us a message.
Types it does not cover return None, and the writer takes the general path.

The bytes are those rosbags writes (tests/datasets/test_bags_cdr.py checks every covered
type against `serialize_cdr(to_ros(record))`): little-endian CDR with the 4-byte
encapsulation header (0x00 0x01 0x00 0x00); each primitive aligned to its own size
counted from the end of that header; a string is a uint32 length (bytes + 1) then its
bytes and a NUL; a sequence is a uint32 count then its elements, padded to their
alignment only when there is at least one (OMG DDS-XTypes 1.3, section 7.4.1, "XCDR
version 1"; rosbags.serde.cdr). Field orders are those of ROS 2 Jazzy's messages and
the sunsync_msgs `.msg` files; field values follow `convert`'s mapping.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from typing import Final

from sunsync.datasets import records as rec
from sunsync.datasets.bags.convert import NOT_PROVIDED, UNKNOWN_VARIANCE_RAD2, quat_from_rpy

_NS_PER_S: Final = 1_000_000_000
_LITTLE_ENDIAN_CDR: Final = b"\x00\x01\x00\x00"
_NAN: Final = float("nan")
# sensor_msgs/Imu "not provided" covariance: -1 in element 0 (convert._imu)
_NOT_PROVIDED9: Final = (NOT_PROVIDED, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
_ZERO3: Final = (0.0, 0.0, 0.0)
_MAX_LAYOUTS: Final = 4096  # a mission meets a few dozen
_SERVICE_GPS: Final = 1  # sensor_msgs/NavSatStatus.SERVICE_GPS, as convert writes


class _Layout:
    """A struct format built field by field with CDR alignment (see the module doc)."""

    def __init__(self) -> None:
        self._fmt = ["<4s"]  # the encapsulation header, outside the alignment count
        self._off = 0

    def put(self, code: str, size: int, count: int = 1) -> _Layout:
        """`count` primitives of struct `code` and byte `size` (none: no padding)."""
        if count == 0:
            return self
        pad = -self._off % size
        if pad:
            self._fmt.append(f"{pad}x")
        self._fmt.append(f"{count}{code}")
        self._off += pad + size * count
        return self

    def time(self) -> _Layout:
        return self.put("i", 4).put("I", 4)  # builtin_interfaces/Time: int32 sec, uint32 nanosec

    def string(self, n_bytes: int) -> _Layout:
        """A string of `n_bytes` encoded bytes; packed from (length + 1, the bytes)."""
        self.put("I", 4)
        self._fmt.append(f"{n_bytes + 1}s")  # struct pads the NUL
        self._off += n_bytes + 1
        return self

    def header(self, frame_bytes: int) -> _Layout:
        return self.time().string(frame_bytes)  # std_msgs/Header

    def f64(self, count: int = 1) -> _Layout:
        return self.put("d", 8, count)

    def struct(self) -> struct.Struct:
        return struct.Struct("".join(self._fmt))


def _stamp(t_ns: int) -> tuple[int, int]:
    sec, nanosec = divmod(int(t_ns), _NS_PER_S)
    return sec, nanosec


class CdrEncoder:
    """CDR bytes of a record, or None when its type is not covered here.

    One encoder per writer: it keeps the structs of the layouts it has met."""

    def __init__(self) -> None:
        self._structs: dict[tuple[object, ...], struct.Struct] = {}
        self._encoders: dict[type, Callable[[object], bytes]] = {
            rec.Clock: self._clock,  # type: ignore[dict-item]
            rec.TfMessage: self._tf,  # type: ignore[dict-item]
            rec.GnssFix: self._fix,  # type: ignore[dict-item]
            rec.Tilt: self._tilt,  # type: ignore[dict-item]
            rec.JointStates: self._joints,  # type: ignore[dict-item]
            rec.Odometry: self._odometry,  # type: ignore[dict-item]
            rec.BatteryState: self._battery,  # type: ignore[dict-item]
            rec.PowerTelemetry: self._power,  # type: ignore[dict-item]
            rec.HardwareStatus: self._hardware,  # type: ignore[dict-item]
            rec.BumperEvent: self._bumper,  # type: ignore[dict-item]
            rec.ExecutiveStatus: self._executive,  # type: ignore[dict-item]
            rec.LinkState: self._link,  # type: ignore[dict-item]
            rec.AutonomyModeState: self._mode,  # type: ignore[dict-item]
            rec.Diagnostics: self._diagnostics,  # type: ignore[dict-item]
        }

    def covers(self, record_type: type) -> bool:
        return record_type in self._encoders

    def encode(self, record: object) -> bytes | None:
        """The message bytes, as rosbags would serialise `convert.to_ros(record)`; None
        for a type not covered. Raises (struct.error, TypeError, ValueError, ...) on a
        value that does not fit, for the caller to take the general path, which says
        what was wrong."""
        encoder = self._encoders.get(type(record))
        return None if encoder is None else encoder(record)

    def _struct(self, key: tuple[object, ...], build: Callable[[], _Layout]) -> struct.Struct:
        s = self._structs.get(key)
        if s is None:
            if len(self._structs) >= _MAX_LAYOUTS:
                self._structs.clear()  # strings of ever new lengths: start again
            s = self._structs[key] = build().struct()
        return s

    # --- one packer per record type (field order: the ROS message's) ----------------

    def _clock(self, r: rec.Clock) -> bytes:
        s = self._struct(("clock",), lambda: _Layout().time())
        return s.pack(_LITTLE_ENDIAN_CDR, *_stamp(r.t_ns))

    def _tf(self, r: rec.TfMessage) -> bytes:
        names = [(t.parent_frame_id.encode(), t.child_frame_id.encode()) for t in r.transforms]
        key = ("tf", *(len(n) for pair in names for n in pair))

        def build() -> _Layout:
            lay = _Layout().put("I", 4)
            for parent, child in names:
                lay.header(len(parent)).string(len(child)).f64(7)
            return lay

        args: list[object] = [_LITTLE_ENDIAN_CDR, len(names)]
        for t, (parent, child) in zip(r.transforms, names, strict=True):
            w, x, y, z = t.quat_wxyz
            args += [*_stamp(t.t_ns), len(parent) + 1, parent, len(child) + 1, child]
            args += [*t.translation_m, x, y, z, w]
        return self._struct(key, build).pack(*args)

    def _fix(self, r: rec.GnssFix) -> bytes:
        frame = r.frame_id.encode()

        def build() -> _Layout:
            lay = _Layout().header(len(frame)).put("b", 1).put("H", 2)  # NavSatStatus
            return lay.f64(3 + 9).put("B", 1)

        cov = r.position_covariance_m2
        if len(cov) != 9:
            raise ValueError("position_covariance_m2 needs 9 values")
        return self._struct(("fix", len(frame)), build).pack(
            _LITTLE_ENDIAN_CDR,
            *_stamp(r.t_ns),
            len(frame) + 1,
            frame,
            int(r.status),
            _SERVICE_GPS,
            r.latitude_deg,
            r.longitude_deg,
            r.altitude_m,
            *cov,
            int(r.covariance_type),
        )

    def _imu_layout(self, frame_bytes: int) -> struct.Struct:
        # sensor_msgs/Imu: header, orientation (x y z w), 9 cov, angular velocity, 9 cov,
        # linear acceleration, 9 cov
        return self._struct(("imu", frame_bytes), lambda: _Layout().header(frame_bytes).f64(37))

    def _tilt(self, r: rec.Tilt) -> bytes:
        frame = r.frame_id.encode()
        w, x, y, z = quat_from_rpy(r.roll_rad, r.pitch_rad, 0.0)
        v = float(r.variance_rad2)
        return self._imu_layout(len(frame)).pack(
            _LITTLE_ENDIAN_CDR,
            *_stamp(r.t_ns),
            len(frame) + 1,
            frame,
            x,
            y,
            z,
            w,
            v,
            0.0,
            0.0,
            0.0,
            v,
            0.0,
            0.0,
            0.0,
            UNKNOWN_VARIANCE_RAD2,
            *_ZERO3,
            *_NOT_PROVIDED9,
            *_ZERO3,
            *_NOT_PROVIDED9,
        )

    def _joints(self, r: rec.JointStates) -> bytes:
        names = [n.encode() for n in r.names]
        n_p, n_v, n_e = len(r.positions), len(r.velocities), len(r.efforts)
        key = ("joints", n_p, n_v, n_e, *(len(n) for n in names))

        def build() -> _Layout:
            lay = _Layout().header(0).put("I", 4)
            for n in names:
                lay.string(len(n))
            for count in (n_p, n_v, n_e):
                lay.put("I", 4).f64(count)
            return lay

        args: list[object] = [_LITTLE_ENDIAN_CDR, *_stamp(r.t_ns), 1, b"", len(names)]
        for n in names:
            args += [len(n) + 1, n]
        args += [n_p, *r.positions, n_v, *r.velocities, n_e, *r.efforts]
        return self._struct(key, build).pack(*args)

    def _odometry(self, r: rec.Odometry) -> bytes:
        frame, child = r.frame_id.encode(), r.child_frame_id.encode()
        pose_cov, twist_cov = r.pose_covariance, r.twist_covariance
        if len(pose_cov) != 36 or len(twist_cov) != 36:
            raise ValueError("an Odometry covariance needs 36 values")
        # nav_msgs/Odometry: header, child_frame_id, pose (position, orientation x y z w,
        # 36 cov), twist (linear, angular, 36 cov)
        s = self._struct(
            ("odom", len(frame), len(child)),
            lambda: _Layout().header(len(frame)).string(len(child)).f64(3 + 4 + 36 + 6 + 36),
        )
        w, x, y, z = r.quat_wxyz
        return s.pack(
            _LITTLE_ENDIAN_CDR,
            *_stamp(r.t_ns),
            len(frame) + 1,
            frame,
            len(child) + 1,
            child,
            *r.position_m,
            x,
            y,
            z,
            w,
            *pose_cov,
            *r.linear_velocity_mps,
            *r.angular_velocity_radps,
            *twist_cov,
        )

    def _battery(self, r: rec.BatteryState) -> bytes:
        bus = r.bus.encode()

        def build() -> _Layout:
            lay = _Layout().header(0).put("f", 4, 7).put("B", 1, 3).put("?", 1)
            return lay.put("I", 4).put("I", 4).string(len(bus)).string(0)

        # sensor_msgs/BatteryState as convert writes it: unmeasured fields NaN, status,
        # health and technology UNKNOWN (0), present, no cells, no serial number
        return self._struct(("battery", len(bus)), build).pack(
            _LITTLE_ENDIAN_CDR,
            *_stamp(r.t_ns),
            1,
            b"",
            r.voltage_v,
            _NAN,
            r.current_a,
            r.charge_ah,
            r.capacity_ah,
            _NAN,
            r.percentage,
            0,
            0,
            0,
            True,
            0,
            0,
            len(bus) + 1,
            bus,
            1,
            b"",
        )

    def _power(self, r: rec.PowerTelemetry) -> bytes:
        a_in, a_out = r.array_input_w, r.mppt_output_w
        if len(a_in) != 2 or len(a_out) != 2:
            raise ValueError("PowerTelemetry arrays need 2 values")
        s = self._struct(("power",), lambda: _Layout().header(0).f64(6))
        return s.pack(
            _LITTLE_ENDIAN_CDR,
            *_stamp(r.t_ns),
            1,
            b"",
            *a_in,
            *a_out,
            r.load_w,
            r.locomotion_w,
        )

    def _hardware(self, r: rec.HardwareStatus) -> bytes:
        names = [name.encode() for name, _ in r.temperatures_c]
        enabled, currents = r.amplifiers_enabled, r.motor_currents_a
        if len(enabled) != 4 or len(currents) != 4:
            raise ValueError("HardwareStatus needs 4 amplifier flags and 4 currents")
        key = ("hardware", *(len(n) for n in names))

        def build() -> _Layout:
            lay = _Layout().header(0).put("?", 1).put("?", 1, 4).f64(4).put("I", 4)
            for n in names:
                lay.string(len(n))
            return lay.put("I", 4).f64(len(names))

        args: list[object] = [_LITTLE_ENDIAN_CDR, *_stamp(r.t_ns), 1, b""]
        args += [bool(r.axle_limit_switch), *(bool(e) for e in enabled), *currents, len(names)]
        for n in names:
            args += [len(n) + 1, n]
        args += [len(names), *(value for _, value in r.temperatures_c)]
        return self._struct(key, build).pack(*args)

    def _bumper(self, r: rec.BumperEvent) -> bytes:
        frame = r.frame_id.encode()
        range_m, bearing = r.nearest_range_m, r.nearest_bearing_rad
        s = self._struct(
            ("bumper", len(frame)),
            lambda: _Layout().header(len(frame)).put("?", 1).f64(2).put("?", 1),
        )
        return s.pack(
            _LITTLE_ENDIAN_CDR,
            *_stamp(r.t_ns),
            len(frame) + 1,
            frame,
            range_m is not None,
            0.0 if range_m is None else float(range_m),
            0.0 if range_m is None or bearing is None else float(bearing),
            bool(r.stop),
        )

    def _executive(self, r: rec.ExecutiveStatus) -> bytes:
        s = self._struct(
            ("executive",),
            lambda: _Layout().header(0).put("i", 4).f64(2).put("i", 4),
        )
        return s.pack(
            _LITTLE_ENDIAN_CDR,
            *_stamp(r.t_ns),
            1,
            b"",
            int(r.goal_index),
            r.schedule_slack_s,
            r.energy_margin_wh,
            int(r.replans),
        )

    def _link(self, r: rec.LinkState) -> bytes:
        s = self._struct(("bool",), lambda: _Layout().put("?", 1))  # std_msgs/Bool
        return s.pack(_LITTLE_ENDIAN_CDR, bool(r.up))

    def _mode(self, r: rec.AutonomyModeState) -> bytes:
        name = r.mode.name.encode()  # std_msgs/String: the enum's name
        s = self._struct(("string", len(name)), lambda: _Layout().string(len(name)))
        return s.pack(_LITTLE_ENDIAN_CDR, len(name) + 1, name)

    def _diagnostics(self, r: rec.Diagnostics) -> bytes:
        # diagnostic_msgs/DiagnosticArray: header, DiagnosticStatus[] (byte level, name,
        # message, hardware_id, KeyValue[] values (key, value))
        statuses = [
            (
                int(s.level),
                (s.name.encode(), s.message.encode(), s.hardware_id.encode()),
                [(k.encode(), v.encode()) for k, v in s.values],
            )
            for s in r.statuses
        ]
        key: tuple[object, ...] = (
            "diagnostics",
            *(
                (tuple(len(b) for b in strings), tuple((len(k), len(v)) for k, v in values))
                for _, strings, values in statuses
            ),
        )

        def build() -> _Layout:
            lay = _Layout().header(0).put("I", 4)
            for _, strings, values in statuses:
                lay.put("B", 1)
                for b in strings:
                    lay.string(len(b))
                lay.put("I", 4)
                for k, v in values:
                    lay.string(len(k)).string(len(v))
            return lay

        args: list[object] = [_LITTLE_ENDIAN_CDR, *_stamp(r.t_ns), 1, b"", len(statuses)]
        for level, strings, values in statuses:
            args.append(level)
            for b in strings:
                args += [len(b) + 1, b]
            args.append(len(values))
            for k, v in values:
                args += [len(k) + 1, k, len(v) + 1, v]
        return self._struct(key, build).pack(*args)
