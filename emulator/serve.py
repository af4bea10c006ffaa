"""`amos-emulator serve`: the MBoard on a pseudo-terminal.

Opens a pty, links its slave side at `--link PATH` and serves the board
protocol (emulator.board) to whatever opens that path, with the body
(emulator.body) behind it. Stops on SIGINT or SIGTERM: exit 0, link removed.

Start-up lines on stdout, one `<key> <value>` per line, flushed, in this order
(a bench reads them up to `ready`):

    link /abs/path/ttyAMOS          the path to open (symlink to the pty slave)
    pty /dev/pts/N                  the pty slave itself
    mode lockstep|realtime
    wire_time on|off
    camera http://127.0.0.1:PORT/stream.mjpg     (only with --camera-port)
    snapshot http://127.0.0.1:PORT/frame.jpg     (only with --camera-port)
    truth /abs/path/truth.jsonl                  (only with --truth)
    ready

Later lines: `disconnected <t_s>` when --disconnect-at fires, and
`stopped <steps>` on a clean exit (within a fraction of a second of the
signal, even mid-reply).

One emulator per link: the server holds an exclusive lock on `.<link
name>.lock` beside the link while it runs; a second one on the same path
exits with an error instead of taking the link over.

Time: in lockstep each well-formed motor frame advances the physics by one
control period (0.0372 s); in realtime the physics steps every 0.0372 s of
wall time with the last commanded angles. A sensor request is answered with
the state after the last step. With wire time (default) each byte costs
10/57600 s on the line in each direction, bytes queue behind each other, and
a reply is complete no earlier than a real 57600 baud 8N1 line would allow
(in realtime mode a frame also takes effect only once it has arrived; in
lockstep the physics runs while the frame is still "on the wire"). Bytes the
host writes faster than the line carries them wait in the board's receive
buffer (RX_BUFFER_BYTES); what does not fit is dropped and counted
(`rx_dropped_bytes` in the truth, a warning in the log), as on a real UART,
so a flood of bytes is never replayed for minutes.

Late and dropped replies (emulator.faults): in realtime a late reply is held
back late_ms and a dropped one never sent; in lockstep the board never makes
the host wait for a fault but sends a lockstep notice at once — the reply is
late by late_ms of simulated time (the reply follows), or will not come
(dropped, or its request was corrupted away on the line) — so the host decides
in simulated time whether it timed out, whatever the machine's load.
"""

from __future__ import annotations

import argparse
import fcntl
import logging
import math
import os
import select
import selectors
import signal
import termios
import time
import tomllib
import tty
from pathlib import Path
from typing import TYPE_CHECKING

from emulator.board import REPLY_LEN, BoardProtocol, Garbage, Junk, ReceivedMotorFrame, SensorRequest
from emulator.camera import CAMERA_AHEAD_M, CameraView
from emulator.errors import EmulatorError
from emulator.faults import FaultInjector, FaultSpec, lockstep_notice, merge, parse_stuck_servo, spec_from_table
from emulator.sensors import SensorEncoder, SensorReply
from emulator.truth import TruthWriter, truth_line
from emulator.wiring import degrees_of_ports

if TYPE_CHECKING:
    from emulator.body import Robot
    from emulator.camera import CameraRenderer
    from emulator.course import Course

log = logging.getLogger(__name__)

BAUD = 57600
#: Seconds one byte takes on the line at 57600 baud, 8N1 (start + 8 data + stop bits).
BYTE_S = 10 / BAUD
#: In realtime mode, a backlog of more steps than this is dropped (time slips).
MAX_CATCH_UP_STEPS = 10
#: With wire time: bytes received but not yet through the 57600 baud line that the
#: board buffers (its firmware's receive ring); more are dropped. Room for a control
#: step's traffic with the original driver's 100-byte request buffer (34 + 100 bytes).
RX_BUFFER_BYTES = 256
#: Most bytes taken from the pty per read, so a flood never starves the stop signal.
READ_CHUNK_BYTES = 4096


class PtyLink:
    """A pty whose slave is linked at `link`; the board reads and writes the master."""

    def __init__(self, link: Path) -> None:
        link = link.absolute()
        if not link.parent.is_dir():
            raise EmulatorError(f"--link {link}: folder {link.parent} does not exist")
        if link.exists() and not link.is_symlink():
            raise EmulatorError(f"--link {link}: exists and is not a symlink; choose another path")
        self._lock = LinkLock(link)
        self.master, self._slave = os.openpty()
        # The board holds the slave open too: its raw settings survive clients
        # coming and going, and the master never reads EIO between clients.
        tty.setraw(self._slave)
        attrs = termios.tcgetattr(self._slave)
        attrs[4] = attrs[5] = termios.B57600
        termios.tcsetattr(self._slave, termios.TCSANOW, attrs)
        os.set_blocking(self.master, False)
        self.slave_name = os.ttyname(self._slave)
        tmp = link.with_name(f".{link.name}.{os.getpid()}")
        try:
            if tmp.is_symlink():
                tmp.unlink()
            os.symlink(self.slave_name, tmp)
            os.replace(tmp, link)
        except OSError as exc:
            self._close_fds()
            self._lock.release()
            raise EmulatorError(f"--link {link}: cannot create the link: {exc}") from None
        self.link = link
        self.open = True

    def read(self) -> bytes:
        """What the host has sent so far, at most READ_CHUNK_BYTES (may be empty)."""
        try:
            return os.read(self.master, READ_CHUNK_BYTES)
        except BlockingIOError:
            return b""

    def write(self, data: bytes) -> None:
        """Send bytes; what the host's full input buffer cannot take is lost, as on a UART."""
        try:
            n = os.write(self.master, data)
        except BlockingIOError:
            n = 0
        if n < len(data):
            log.warning("host is not reading: %d reply bytes lost", len(data) - n)

    def _close_fds(self) -> None:
        for fd in (self.master, self._slave):
            try:
                os.close(fd)
            except OSError:
                pass

    def close(self) -> None:
        """Close the pty and remove the link (if it still points at this pty)."""
        if not self.open:
            return
        self.open = False
        self._close_fds()
        try:
            if os.readlink(self.link) == self.slave_name:
                self.link.unlink()
        except OSError:
            pass
        self._lock.release()


class LinkLock:
    """An exclusive lock on `.<name>.lock` beside a link path, so two emulators never share a link.

    The lock file is removed while still locked on release; a process that
    locked a file already unlinked this way sees another inode at the path
    and tries again.
    """

    def __init__(self, link: Path) -> None:
        self.path = link.with_name(f".{link.name}.lock")
        while True:
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            except OSError as exc:
                raise EmulatorError(f"--link {link}: cannot create the lock file {self.path}: {exc}") from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = os.read(fd, 32).decode(errors="replace").strip() or "unknown"
                os.close(fd)
                raise EmulatorError(f"--link {link}: another emulator (pid {holder}) is serving this link;"
                                    " stop it or choose another path") from None
            try:
                same = os.fstat(fd).st_ino == os.stat(self.path).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        self._fd: int | None = fd

    def release(self) -> None:
        if self._fd is None:
            return
        try:
            self.path.unlink()
        except OSError:
            pass
        os.close(self._fd)  # closing drops the lock
        self._fd = None


class BoardServer:
    """The pty loop around BoardProtocol, the body, sensors, faults and truth."""

    def __init__(self, link: PtyLink, robot: Robot, course: Course, *, period_s: float, lockstep: bool, wire_time: bool,
                 faults: FaultInjector, encoder: SensorEncoder, truth: TruthWriter | None, stop_fd: int) -> None:
        self.link = link
        self.stop_fd = stop_fd
        self.stopping = False
        self.period_s = period_s
        self.robot = robot
        self.course = course
        self.lockstep = lockstep
        self.byte_s = BYTE_S if wire_time else 0.0
        self.faults = faults
        self.encoder = encoder
        self.truth = truth
        self.protocol = BoardProtocol()
        #: Lockstep with corruption: the host's bytes as sent, to find requests the line corrupted away.
        self._sent = BoardProtocol() if lockstep and faults.spec.corrupt_rate > 0 else None
        self.steps = 0
        self.frames = 0
        self.garbage_bytes = 0
        self.rx_dropped_bytes = 0
        self._drops_logged = 0
        self.stuck: list[str] = []
        self.command_deg: list[float] = robot.state.joint_deg.tolist()
        self.disconnected = False
        self._rx_end = 0.0
        self._tx_end = 0.0
        self._view = self._camera_view()

    def camera_view(self) -> CameraView:
        """What the camera sees now (called from the camera's threads)."""
        return self._view

    def _camera_view(self) -> CameraView:
        state = self.robot.state
        ahead = state.x_m + CAMERA_AHEAD_M
        return CameraView(self.steps, ahead, state.speed_m_s, self.course.terrain_at(ahead).terrain)

    def run(self) -> None:
        """Serve until a byte arrives on the stop fd."""
        sel = selectors.DefaultSelector()
        sel.register(self.stop_fd, selectors.EVENT_READ, "stop")
        sel.register(self.link.master, selectors.EVENT_READ, "pty")
        period = self.period_s
        next_step = time.monotonic() + period
        try:
            while True:
                clocked = not self.lockstep and not self.disconnected
                timeout = max(0.0, next_step - time.monotonic()) if clocked else None
                for key, _ in sel.select(timeout):
                    if key.data == "stop":
                        return
                    data = self.link.read()
                    if data:
                        self._on_bytes(data, time.monotonic())
                    if self.stopping:
                        return
                if clocked:
                    now = time.monotonic()
                    if now - next_step > MAX_CATCH_UP_STEPS * period:
                        log.warning("realtime: %.0f ms behind, skipping ahead", (now - next_step) * 1e3)
                        next_step = now
                    while now >= next_step and not self.disconnected:
                        self._step()
                        next_step += period
                    if self.stopping:
                        return
                if self.disconnected and self.link.master in sel.get_map():
                    sel.unregister(self.link.master)
        finally:
            sel.close()

    def _on_bytes(self, data: bytes, t_read: float) -> None:
        """Handle bytes from the host. In lockstep the host waits for the reply, so the next reply's
        noise is drawn after it. (The truth line stays before the reply: a reader that has the
        reply finds the step's line in the file.)"""
        self._handle_bytes(data, t_read)
        if self.lockstep:
            self.encoder.prepare(self.steps + 1)

    def _handle_bytes(self, data: bytes, t_read: float) -> None:
        data = self._into_rx_buffer(data, t_read)
        sent = self._requests_in(self._sent, data)
        data = self.faults.corrupt(data)
        seen = 0
        start = max(self._rx_end, t_read)
        first = self.protocol.bytes_received
        self._rx_end = start + len(data) * self.byte_s
        for event in self.protocol.receive_data(data):
            arrival = start + (event.end - first) * self.byte_s
            if isinstance(event, ReceivedMotorFrame):
                if not self.lockstep:  # in lockstep only the replies' timing shows
                    self._wait_until(arrival)
                if self.stopping:
                    return
                self._on_frame(event)
            elif isinstance(event, SensorRequest):
                seen += 1
                self._on_request(arrival)
            elif isinstance(event, Garbage):
                self.garbage_bytes += event.n_bytes
                log.info("skipped %d garbage bytes", event.n_bytes)
            elif isinstance(event, Junk):
                log.debug("skipped %d bytes after a sensor request", event.n_bytes)
            if self.disconnected or self.stopping:
                return
        if sent > seen:  # lockstep: the host would wait for these in vain
            log.info("fault: %d sensor request(s) corrupted on the line", sent - seen)
            self.link.write(lockstep_notice(None) * (sent - seen))
        # Everything the host had written is read: a request's junk tail is over.
        self.protocol.line_idle()
        if self._sent is not None:
            self._sent.line_idle()

    @staticmethod
    def _requests_in(protocol: BoardProtocol | None, data: bytes) -> int:
        """Sensor requests in ``data`` as ``protocol`` parses it (0 without one)."""
        if protocol is None:
            return 0
        return sum(isinstance(e, SensorRequest) for e in protocol.receive_data(data))

    def _into_rx_buffer(self, data: bytes, t_read: float) -> bytes:
        """The part of data the board's receive buffer takes at t_read; the rest is dropped and counted."""
        if not self.byte_s:
            return data
        waiting = max(0.0, self._rx_end - t_read) / self.byte_s  # bytes still on their way through the line
        room = max(0, RX_BUFFER_BYTES - math.ceil(waiting - 1e-9))
        if len(data) <= room:
            return data
        self.rx_dropped_bytes += len(data) - room
        if self.rx_dropped_bytes >= 2 * self._drops_logged:  # 1, 2, 4, ... so a flood logs a few lines
            log.warning("receive buffer full: %d bytes dropped so far (the host writes faster than %d baud)",
                        self.rx_dropped_bytes, BAUD)
            self._drops_logged = self.rx_dropped_bytes
        return data[:room]

    def _wait_until(self, t: float) -> None:
        """Sleep until monotonic time t, or until the stop signal (then `stopping` is set)."""
        delay = t - time.monotonic()
        if delay > 0 and select.select([self.stop_fd], [], [], delay)[0]:
            self.stopping = True

    def _on_frame(self, frame: ReceivedMotorFrame) -> None:
        self.frames += 1
        self.command_deg = degrees_of_ports(frame.ports)
        self.robot.set_targets(self.command_deg)
        if self.lockstep:
            self._step()

    def _on_request(self, arrival: float) -> None:
        if self.faults.drop_reply():
            log.info("fault: dropped the reply to a sensor request")
            if self.lockstep:
                self.link.write(lockstep_notice(None))
            return
        state = self.robot.state
        reading = SensorReply(self.steps, state.foot_force_N, state.current_A, state.pitch_deg)
        reply = self.faults.corrupt(self.protocol.reply(self.encoder.channel_bytes(reading)))
        late_s = self.faults.reply_delay_s()
        done = max(arrival, self._tx_end) + REPLY_LEN * self.byte_s + (0.0 if self.lockstep else late_s)
        self._wait_until(done)
        if self.stopping:
            return
        self._tx_end = done
        self.link.write(lockstep_notice(late_s) + reply if self.lockstep and late_s else reply)

    def _step(self) -> None:
        for servo in self.faults.servos_to_stick(self.robot.state.t_s):
            self.robot.stick_servo(servo.index)
            self.stuck.append(servo.motor)
            log.info("fault: servo %s stuck at %.3f s", servo.motor, self.robot.state.t_s)
        self.robot.step(self.period_s)
        self.steps += 1
        state = self.robot.state
        self._view = self._camera_view()
        if self.truth is not None:
            self.truth.write(truth_line(self.steps, state, self._view.terrain, self.command_deg, self.frames,
                                        self.garbage_bytes, self.rx_dropped_bytes, self.stuck,
                                        self.robot.leg_points_world(), self.robot.ground_profile()))
        if self.faults.disconnect_due(state.t_s):
            self.link.close()
            self.disconnected = True
            print(f"disconnected {state.t_s:.4f}", flush=True)


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("serve", help="serve the MBoard on a pty (the default command)",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--link", type=Path, required=True, metavar="PATH", help="path of the symlink to the pty slave")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--course", type=Path, metavar="FILE", help="course TOML ([[segment]] tables, optional [faults])")
    where.add_argument("--terrain", metavar="NAME", help="a uniform course of this terrain or group (default floor)")
    p.add_argument("--mode", choices=("lockstep", "realtime"), default="lockstep",
                   help="lockstep: one control period per motor frame (default); realtime: wall clock")
    p.add_argument("--no-wire-time", dest="wire_time", action="store_false",
                   help="do not emulate the 57600 baud line's byte times")
    p.add_argument("--truth", type=Path, metavar="FILE", help="write ground truth JSON lines here, one per step")
    p.add_argument("--log-json", type=Path, metavar="FILE",
                   help="write log records (INFO and above) here as JSON lines with simulated time t_s")
    p.add_argument("--seed", type=int, default=0, metavar="N", help="seed of body, sensor noise, faults, textures")
    cam = p.add_argument_group("camera")
    cam.add_argument("--camera-port", type=int, metavar="N", help="serve the camera on 127.0.0.1:N (0 = a free port)")
    cam.add_argument("--camera-fps", type=float, default=15.0, metavar="FPS", help="MJPEG stream rate (default 15)")
    cam.add_argument("--camera-size", default="640x360", metavar="WxH", help="picture WxH (default 640x360)")
    cam.add_argument("--images", type=Path, metavar="DIR", help="labelled image folder <DIR>/<class>/<image>")
    cam.add_argument("--image-range", default="0:1", metavar="A:B",
                     help="fraction A:B of each class's sorted file list to show (default 0:1)")
    cam.add_argument("--image-step-m", type=float, default=0.25, metavar="M",
                     help="metres walked per image shown (default 0.25)")
    flt = p.add_argument_group("faults (override the course file's [faults] table)")
    flt.add_argument("--corrupt-rate", type=float, metavar="P", help="probability that a byte on the cable is corrupted")
    flt.add_argument("--drop-rate", type=float, metavar="P", help="probability that a sensor request gets no reply")
    flt.add_argument("--late-rate", type=float, metavar="P", help="probability that a reply is late")
    flt.add_argument("--late-ms", type=float, metavar="MS", help="how late a late reply is (default 50 ms)")
    flt.add_argument("--stuck-servo", action="append", metavar="NAME[@SECONDS]",
                     help="servo stops following commands from that simulated time (repeatable)")
    flt.add_argument("--disconnect-at", type=float, metavar="SECONDS",
                     help="close the pty at this simulated time")
    p.set_defaults(func=_main)


def _load_course(args: argparse.Namespace) -> tuple[Course, FaultSpec]:
    from emulator.course import Course, parse_course

    if args.course is None:
        return Course.uniform(args.terrain or "floor"), FaultSpec()
    try:
        text = args.course.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise EmulatorError(f"cannot read course file {args.course}: {exc}") from None
    course = parse_course(text, str(args.course))
    table = tomllib.loads(text).get("faults")
    spec = FaultSpec() if table is None else spec_from_table(table, f"{args.course}: [faults]")
    return course, spec


def _camera_size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise EmulatorError(f"--camera-size {text!r}: expected WxH, e.g. 640x360") from None
    return w, h


def _main(args: argparse.Namespace) -> int:
    from emulator.body import CONTROL_PERIOD_S, Robot

    course, file_faults = _load_course(args)
    stuck = tuple(parse_stuck_servo(s) for s in args.stuck_servo) if args.stuck_servo else None
    spec = merge(file_faults, corrupt_rate=args.corrupt_rate, drop_rate=args.drop_rate,
                 late_rate=args.late_rate, late_ms=args.late_ms, stuck_servo=stuck,
                 disconnect_at=args.disconnect_at)
    renderer = _make_renderer(args, {s.terrain for s in course.segments})
    robot = Robot(course, seed=args.seed)

    stop_r, stop_w = os.pipe()
    os.set_blocking(stop_w, False)
    old_wakeup = signal.set_wakeup_fd(stop_w)
    old_handlers = {s: signal.signal(s, lambda *_: None) for s in (signal.SIGINT, signal.SIGTERM)}
    link = camera = truth = logs = None
    try:
        if args.log_json is not None:
            from emulator.logjson import JsonLogWriter

            logs = JsonLogWriter(args.log_json, lambda: robot.state.t_s)
        link = PtyLink(args.link)
        truth = TruthWriter(args.truth) if args.truth is not None else None
        server = BoardServer(link, robot, course, period_s=CONTROL_PERIOD_S, lockstep=args.mode == "lockstep",
                             wire_time=args.wire_time, faults=FaultInjector(spec, args.seed),
                             encoder=SensorEncoder(args.seed), truth=truth, stop_fd=stop_r)
        lines = [f"link {link.link}", f"pty {link.slave_name}", f"mode {args.mode}",
                 f"wire_time {'on' if args.wire_time else 'off'}"]
        if renderer is not None:
            from emulator.camera import CameraServer

            camera = CameraServer(renderer, server.camera_view, args.camera_port, args.camera_fps)
            lines += [f"camera {camera.stream_url}", f"snapshot {camera.snapshot_url}"]
        if truth is not None:
            lines.append(f"truth {truth.path.absolute()}")
        print("\n".join(lines + ["ready"]), flush=True)
        server.run()
        if server.rx_dropped_bytes:
            log.warning("receive buffer overflowed: %d bytes dropped in all", server.rx_dropped_bytes)
        print(f"stopped {server.steps}", flush=True)
        return 0
    finally:
        for closable in (camera, link, truth, logs):
            if closable is not None:
                closable.close()
        signal.set_wakeup_fd(old_wakeup)
        for sig, handler in old_handlers.items():
            signal.signal(sig, handler)
        os.close(stop_r)
        os.close(stop_w)


def _make_renderer(args: argparse.Namespace, terrains: set[str]) -> CameraRenderer | None:
    """The camera's renderer, or None without --camera-port (camera options are checked anyway)."""
    from emulator.camera import CameraRenderer, FolderImages, TextureImages, parse_image_range

    image_range = parse_image_range(args.image_range)
    size = _camera_size(args.camera_size)
    if args.camera_port is None:
        return None
    import cv2

    cv2.setNumThreads(1)  # the machine is shared; one picture at a time is plenty
    if args.images is not None:
        source = FolderImages(args.images, image_range)
    else:
        source = TextureImages(seed=args.seed)
    source.require(terrains)
    return CameraRenderer(source, size, args.image_step_m)
