"""A ROS log as a frame source, whatever container holds it (:class:`RosLogSource`).

Opening chooses the topics (:mod:`vo_eval.io.topics`), checks their encodings, reads
every message of the chosen topics once — the stamps of the images (read in place where
the serialisation allows, payloads not decoded), the CameraInfo, the poses, the Imu —
and decodes the first colour and depth image; ``frame_loaders()`` then reads the images
again, lazily and in order, and leaves each frame's decoding to its loader (``frames()``
decodes one frame at a time).

Times are int ns: ``header.stamp`` by default, the container's log time with
``TopicOptions.use_log_time``.
"""

from __future__ import annotations

import functools
from array import array
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any, Self

import numpy as np
from numpy.typing import NDArray

from vo_eval.config import CameraConfig, Config
from vo_eval.errors import InputError
from vo_eval.frames import FrameLoader, RGBDFrame, load_each
from vo_eval.io import topics as tp
from vo_eval.io.images import ImageLimit
from vo_eval.io.ros import poses
from vo_eval.io.ros.container import LogContainer, TopicDecoder, header_stamp_ns
from vo_eval.io.ros.fields import get_int, get_stamp_ns
from vo_eval.io.ros.images import CameraInfos, camera_from_info, decode_colour, decode_depth
from vo_eval.io.ros.imu import ImuCollector
from vo_eval.io.ros.poses import PoseCollector
from vo_eval.io.tum import associate
from vo_eval.trajectory import Trajectory3D


def associate_stamps(
    rgb_ns: NDArray[np.int64], depth_ns: NDArray[np.int64], max_dt_ns: int
) -> NDArray[np.intp]:
    """:func:`vo_eval.io.tum.associate` (the same rule as a TUM folder) on unsorted stamps.

    Returns:
        (k, 2) indices into ``rgb_ns`` and ``depth_ns``, in colour time order.
    """
    order_r = np.argsort(rgb_ns, kind="stable")
    order_d = np.argsort(depth_ns, kind="stable")
    ri, di = associate(rgb_ns[order_r], depth_ns[order_d], max_dt_ns)
    return np.stack([order_r[ri], order_d[di]], axis=1).astype(np.intp).reshape(-1, 2)


@dataclass
class _Pass:
    """What the one pass over the log at opening reads, and what it found.

    Attributes:
        info, gt, odom, imu: the topics of those roles (None: not used).
        static_tf: ``/tf_static``, read into the ground truth's TF tree when that is a TF
            topic (None: not read).
        wanted: every topic read, in role order.
        where: topic → ``"<log>: topic '<topic>'"`` for messages.
        decoders: topic → its decoder.
        poses: ground-truth/odometry topic → its collector.
        estimates: ``(topic, parent, child)`` of each ``--estimate`` topic → its collector.
        accel: the Imu collector (None: no usable Imu topic).
        stamps: colour/depth topic → the stamps of its messages, in log order (int ns).
        first: colour/depth topic → its first payload.
        infos: the CameraInfo messages: the first, the others checked against it.
    """

    info: str | None
    gt: str | None
    odom: str | None
    imu: str | None = None
    static_tf: str | None = None
    wanted: list[str] = field(default_factory=list)
    where: dict[str, str] = field(default_factory=dict)
    decoders: dict[str, TopicDecoder] = field(default_factory=dict)
    poses: dict[str, PoseCollector] = field(default_factory=dict)
    estimates: dict[tuple[str, str | None, str | None], PoseCollector] = field(
        default_factory=dict
    )
    accel: ImuCollector | None = None
    stamps: dict[str, array[int]] = field(default_factory=dict)
    first: dict[str, bytes] = field(default_factory=dict)
    infos: CameraInfos | None = None


class RosLogSource:
    """A ROS log as a :class:`~vo_eval.frames.FrameSource` (docs/ARCHITECTURE.md).

    Attributes:
        path: the log.
        selection: the topics chosen for each role and why (after ``open()``).
        notes: things the user should know (truncation, dropped samples).
        truncation: where a cut log's data stops (``run`` marks the trial), else "".
    """

    def __init__(
        self,
        path: Path,
        cfg: Config,
        topics: tp.TopicOptions | None,
        container: Callable[[Path], LogContainer],
    ) -> None:
        self.path = Path(path)
        self.cfg = cfg
        self.options = topics or tp.TopicOptions()
        self.notes: list[str] = []
        self.truncation = ""
        self._container = container
        self._log: LogContainer | None = None

    def __enter__(self) -> Self:
        self.open()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def close(self) -> None:
        log, self._log = self._log, None
        if log is not None:
            log.close()

    def open(self) -> None:
        """Validate everything and index the stamps (module docstring); whatever was
        opened is closed again if a check fails."""
        log = self._container(self.path)
        try:
            self.notes = list(log.notes)
            self.truncation = log.truncation
            if log.truncation and not log.types():
                # Cut inside its first chunk (or before it): no topic to choose from, and
                # "use --rgb-topic" would be beside the point.
                where = log.truncation.removeprefix(f"{self.path}: ")
                raise InputError(f"{self.path}: no message can be read before the cut: {where}")
            try:
                self._open(log)
            except InputError as exc:
                if log.indexed or not log.notes:
                    raise
                # A missing topic or message in a cut file: say the cut is the likely cause.
                raise InputError(f"{exc}; note: {log.notes[0]}") from exc
        except BaseException:
            log.close()
            raise
        self._log = log

    # -- opening, step by step ----------------------------------------------------------

    def _open(self, log: LogContainer) -> None:
        run = self._choose_topics(log)
        self._add_imu(log, run)
        self._read_once(log, run)
        first_colour = self._check_camera(run)
        self._gt = run.poses[run.gt].trajectory(run.where[run.gt], self.notes) if run.gt else None
        self._odom = (
            run.poses[run.odom].trajectory(run.where[run.odom], self.notes) if run.odom else None
        )
        self._accel = None
        if run.accel is not None:
            try:
                colour_frame = str(getattr(getattr(first_colour, "header", None), "frame_id", ""))
                self._accel = run.accel.accelerometer(colour_frame, self.notes)
            except InputError as exc:
                self._imu_failed(str(exc))
        self._associate(run)
        self._decoders = run.decoders
        self._estimates = {
            key: c.trajectory(run.where[key[0]], self.notes, "--estimate NAME=/topic:parent->child")
            for key, c in run.estimates.items()
        }

    def _choose_topics(self, log: LogContainer) -> _Pass:
        """The topic of each role, their decoders and the pose collectors."""
        src = str(self.path)
        sel = tp.select_topics(log.types(), self.options, src)
        self.selection = sel
        several, self._gt_problem = tp.check_several_types(log.several_types(), sel, src)
        self.notes += several
        self._rgb = sel.require("rgb", src)
        self._depth = sel.require("depth", src)
        if self._rgb == self._depth:
            raise InputError(f"{src}: colour and depth are the same topic {self._rgb!r}")
        gt = sel.require("gt", src) if "gt" in sel.candidates else sel.get("gt")
        odom = sel.get("odom")
        for role, topic, what in (("gt", gt, "ground truth"), ("odom", odom, "wheel odometry")):
            if topic is not None and not sel.how[role].startswith("explicit"):
                # Found, not named: say which, so a wrong guess is seen (--gt-topic and
                # --odom-topic choose).
                self.notes.append(f"{what} from {topic!r} ({sel.how[role]})")
        run = _Pass(info=sel.get("camera_info"), gt=gt, odom=None if odom == gt else odom)
        run.wanted = [t for t in (self._rgb, self._depth, run.info, run.gt, run.odom) if t]
        run.where = {t: f"{src}: topic {t!r}" for t in run.wanted}
        run.decoders = {t: log.decoder(t) for t in run.wanted}
        opts = self.options
        asked = (opts.gt_parent_frame, opts.gt_child_frame)
        preset = (opts.gt_parent_frame or sel.gt_frames[0], opts.gt_child_frame or sel.gt_frames[1])
        if run.gt:
            run.poses[run.gt] = PoseCollector(run.gt, sel.types[run.gt], opts, preset)
            static = poses.TF_STATIC
            if sel.types[run.gt] == tp.TF_MESSAGE and sel.types.get(static) == tp.TF_MESSAGE:
                if static != run.gt:  # its static frames join the ground truth's TF tree
                    self._add_static_tf(log, run, static)
        if run.odom:
            run.poses[run.odom] = PoseCollector(run.odom, sel.types[run.odom], opts, asked)
        run.stamps = {self._rgb: array("q"), self._depth: array("q")}
        self._add_estimates(log, run)
        return run

    def _add_estimates(self, log: LogContainer, run: _Pass) -> None:
        """A collector per ``--estimate`` topic (``TopicOptions.estimate_topics``)."""
        types = self.selection.types
        for key in self.options.estimate_topics:
            topic, parent, child = key
            if types.get(topic) not in tp.ESTIMATE_TYPES:
                near = sorted(t for t, v in types.items() if v in tp.ESTIMATE_TYPES)
                what = f"has type {types[topic]!r}" if topic in types else (
                    "is not in the log, nor a file or folder on disk"
                )
                raise InputError(
                    f"{self.path}: estimate topic {topic!r} {what} (pose topics: {near!r})"
                )
            if parent is not None and types[topic] != tp.TF_MESSAGE:
                raise InputError(
                    f"{self.path}: estimate topic {topic!r} has type {types[topic]!r}: "
                    f"':{parent}->{child}' picks a transform of a TF topic only"
                )
            if topic not in run.decoders:
                run.wanted.append(topic)
                run.where[topic] = f"{self.path}: topic {topic!r}"
                run.decoders[topic] = log.decoder(topic)
            run.estimates[key] = PoseCollector(topic, types[topic], self.options, (parent, child))

    def _add_static_tf(self, log: LogContainer, run: _Pass, topic: str) -> None:
        """``/tf_static`` beside a TF ground truth; one whose type cannot be decoded is
        only noted (a chain through it then names the frame it cannot find)."""
        try:
            run.decoders[topic] = log.decoder(topic)
        except InputError as exc:
            self.notes.append(f"{exc} (its static transforms are not used)")
            return
        run.static_tf = topic
        run.wanted.append(topic)
        run.where[topic] = f"{self.path}: topic {topic!r}"

    def _add_imu(self, log: LogContainer, run: _Pass) -> None:
        """The Imu topic, if any: a detected one that cannot be decoded is only noted."""
        self._accel_error: str | None = None
        imu = self.selection.get("imu")
        if imu is None:
            return
        try:
            run.decoders[imu] = log.decoder(imu)
        except InputError as exc:
            self._imu_failed(str(exc))
            return
        run.imu = imu
        run.wanted.append(imu)
        run.where[imu] = f"{self.path}: topic {imu!r}"
        run.accel = ImuCollector(run.where[imu], self.options.use_log_time, run.decoders[imu])

    def _read_once(self, log: LogContainer, run: _Pass) -> None:
        """One pass over the chosen topics: image stamps, the first CameraInfo, the poses
        and the Imu samples."""
        use_log_time = self.options.use_log_time
        for topic, log_time, data in log.messages(run.wanted):
            decoder = run.decoders[topic]
            if topic in run.stamps:
                stamp = log_time if use_log_time else header_stamp_ns(decoder.encoding, data)
                if stamp is None:
                    stamp = get_stamp_ns(decoder.decode(data), "header.stamp", run.where[topic])
                run.stamps[topic].append(stamp)
                run.first.setdefault(topic, data)
            elif topic == run.info:
                if run.infos is None:
                    run.infos = CameraInfos(run.where[topic])
                run.infos.add(data, decoder.encoding, decoder.decode)
            elif topic == run.imu:
                if run.accel is not None:
                    try:
                        run.accel.add(data, log_time)
                    except InputError as exc:
                        self._imu_failed(str(exc))
                        run.accel = None
            elif topic == run.static_tf and run.gt is not None:
                run.poses[run.gt].add(decoder.decode(data), log_time, run.where[topic], True)
            else:
                msg = decoder.decode(data)
                if topic in run.poses:
                    run.poses[topic].add(msg, log_time, run.where[topic])
                for (est_topic, _, _), collector in run.estimates.items():
                    if est_topic == topic:
                        collector.add(msg, log_time, run.where[topic])
        for topic in (self._rgb, self._depth):
            if not run.stamps[topic]:
                raise InputError(f"{self.path}: topic {topic!r} has no messages")
            stamps = np.sort(np.frombuffer(run.stamps[topic], np.int64))
            (same,) = np.nonzero(stamps[1:] == stamps[:-1])
            if same.size:  # a TUM folder's duplicate is refused too; pairing dropped one
                more = f", and {same.size - 1} more" if same.size > 1 else ""
                hint = "" if use_log_time else " (--use-log-time stamps them by the log)"
                raise InputError(
                    f"{run.where[topic]}: two images are stamped {stamps[same[0]]} ns{more}: "
                    f"a frame's stamp must be its own{hint}"
                )

    def _check_camera(self, run: _Pass) -> Any:
        """The intrinsics, the image limit, and the first colour and depth image decoded
        (so that a bad encoding fails at opening); returns the first colour message."""
        self._camera: CameraConfig | None = None
        w = h = 0
        if run.info is not None:
            if run.infos is None:
                raise InputError(f"{run.where[run.info]}: no CameraInfo messages")
            info = run.infos.first
            self._camera = camera_from_info(info, self.cfg.camera, run.where[run.info])
            w = get_int(info, "width", run.where[run.info])
            h = get_int(info, "height", run.where[run.info])
        # The camera's size bounds every image; without a CameraInfo size, the config's cap.
        self._limit = ImageLimit.of(self.cfg.input, w, h)
        types, where = self.selection.types, run.where
        colour_msg = run.decoders[self._rgb].decode(run.first[self._rgb])
        colour0 = decode_colour(colour_msg, types[self._rgb], where[self._rgb], self._limit)
        depth_msg = run.decoders[self._depth].decode(run.first[self._depth])
        decode_depth(depth_msg, types[self._depth], where[self._depth], self._limit)
        if run.info is not None and (w, h) != (0, 0):
            if (w, h) != (colour0.shape[1], colour0.shape[0]):
                raise InputError(
                    f"{where[run.info]}: CameraInfo is for {w}x{h} images but {self._rgb!r} "
                    f"is {colour0.shape[1]}x{colour0.shape[0]}"
                )
        return colour_msg

    def _associate(self, run: _Pass) -> None:
        """Pair colour and depth stamps (the TUM rule)."""
        rgb_ns = np.frombuffer(run.stamps[self._rgb], np.int64).copy()
        depth_ns = np.frombuffer(run.stamps[self._depth], np.int64).copy()
        max_dt_ns = round(self.cfg.association.max_dt_s * 1e9)
        self._pairs = associate_stamps(rgb_ns, depth_ns, max_dt_ns)
        if self._pairs.shape[0] == 0:
            raise InputError(
                f"{self.path}: no {self._rgb!r} image has a {self._depth!r} image within "
                f"association.max_dt_s = {self.cfg.association.max_dt_s!r} s"
            )
        self._stamps = rgb_ns[self._pairs[:, 0]]
        self._counts = {t: len(v) for t, v in run.stamps.items()}

    def _imu_failed(self, message: str) -> None:
        """An Imu topic the user named must be usable; a detected one only when it is used."""
        if self.options.imu_topic is not None:
            raise InputError(message)
        self._accel_error = message
        self.notes.append(f"{message} (only a problem if levelling from the accelerometer)")

    # -- the FrameSource ----------------------------------------------------------------

    def _opened(self) -> LogContainer:
        if self._log is None:
            raise RuntimeError(f"{type(self).__name__} used outside its `with` block")
        return self._log

    def __len__(self) -> int:
        self._opened()
        return int(self._pairs.shape[0])

    @property
    def stamps_ns(self) -> NDArray[np.int64]:
        """(n,) colour stamps of the associated frames, ns (indexed when opened)."""
        self._opened()
        return self._stamps

    def frames(self) -> Iterator[RGBDFrame]:
        """Associated frames in colour-stamp order, decoded one at a time."""
        return load_each(self.frame_loaders())

    def frame_loaders(self) -> Iterator[FrameLoader]:
        """Associated frames in colour-stamp order as loaders: the log is read and the
        messages deserialised here, in order; each loader decodes its colour and depth
        image (:class:`~vo_eval.frames.FrameSource`)."""
        log = self._opened()
        rgb, depth = self._rgb, self._depth
        n = self._pairs.shape[0]
        # message ordinal on its topic → the frame it belongs to (-1: unpaired)
        slot = {t: np.full(self._counts[t], -1, np.intp) for t in (rgb, depth)}
        slot[rgb][self._pairs[:, 0]] = np.arange(n)
        slot[depth][self._pairs[:, 1]] = np.arange(n)
        pending: dict[str, dict[int, bytes]] = {rgb: {}, depth: {}}
        seen = {rgb: 0, depth: 0}
        nxt = 0
        for topic, _, data in log.messages((rgb, depth)):
            k, seen[topic] = seen[topic], seen[topic] + 1
            if k < slot[topic].shape[0] and slot[topic][k] >= 0:
                pending[topic][int(slot[topic][k])] = data
            while nxt in pending[rgb] and nxt in pending[depth]:
                colour_msg = self._decoders[rgb].decode(pending[rgb].pop(nxt))
                depth_msg = self._decoders[depth].decode(pending[depth].pop(nxt))
                yield functools.partial(
                    self._load_frame, int(self._stamps[nxt]), colour_msg, depth_msg
                )
                nxt += 1
        if nxt < n:
            raise InputError(f"{self.path}: the log changed while reading ({nxt} of {n} frames)")

    def _load_frame(self, stamp_ns: int, colour_msg: Any, depth_msg: Any) -> RGBDFrame:
        """One frame's colour and depth messages decoded into images."""
        rgb, depth, types = self._rgb, self._depth, self.selection.types
        colour = decode_colour(colour_msg, types[rgb], f"{self.path}: topic {rgb!r}", self._limit)
        depth_m = decode_depth(
            depth_msg, types[depth], f"{self.path}: topic {depth!r}", self._limit
        )
        if depth_m.shape != colour.shape[:2]:
            raise InputError(
                f"{self.path}: frame at {stamp_ns} ns: depth {depth_m.shape} and colour "
                f"{colour.shape[:2]} differ in size (is the depth registered?)"
            )
        return RGBDFrame(stamp_ns, colour, depth_m, f"{self.path}:{rgb}")

    def ground_truth(self) -> Trajectory3D | None:
        self._opened()
        if self._gt is None and self._gt_problem:
            raise InputError(self._gt_problem)
        return self._gt

    def odometry(self) -> Trajectory3D | None:
        self._opened()
        if self._odom is None and "odom" in self.selection.candidates:
            self.selection.require("odom", str(self.path))
        return self._odom

    def estimate(self, topic: str, parent: str | None, child: str | None) -> Trajectory3D:
        """The poses of an ``--estimate`` topic (one of ``TopicOptions.estimate_topics``).

        Raises:
            InputError: the topic was not asked for when the log was opened.
        """
        self._opened()
        key = (topic, parent, child)
        if key not in self._estimates:
            raise InputError(f"{self.path}: estimate topic {topic!r} was not read")
        return self._estimates[key]

    def accelerometer(self) -> NDArray[np.float64] | None:
        """The Imu topic's ``linear_acceleration`` as (n, 4) ``t_s, fx, fy, fz`` in stamp
        order: t_s in s (header stamps, or log time with ``use_log_time``), the specific
        force (m/s², pointing up at rest, REP 145) in the colour camera's optical frame —
        the same array as :meth:`vo_eval.io.tum.TumSource.accelerometer`. ``None`` when
        the log has no Imu topic.

        No TF is applied: the Imu's ``header.frame_id`` must be the colour image's frame,
        or a frame named ``*optical_frame`` (RealSense ``camera_imu_optical_frame``,
        ``camera_accel_optical_frame``), taken as axis-aligned with it, with a note.
        Messages with ``linear_acceleration_covariance[0] = -1`` carry no acceleration
        and are skipped.

        Raises:
            InputError: the Imu is in another frame, has no usable samples, or several
                Imu topics qualify. A topic named with ``imu_topic`` is checked already in
                ``open()``; a detected one only here, so that a log with an unusable Imu
                still runs when the levelling comes from the config.
        """
        self._opened()
        if self._accel_error is not None:
            raise InputError(self._accel_error)
        if self._accel is None and "imu" in self.selection.candidates:
            self.selection.require("imu", str(self.path))
        return self._accel

    def camera(self) -> CameraConfig | None:
        """Intrinsics from the log's CameraInfo (they override the config), else ``None``."""
        self._opened()
        return self._camera
