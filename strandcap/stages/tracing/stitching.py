"""Stage II.3 stitching (paper section 3.2): OverlapMerge(TipLink(JunctionCleanup(
EnclosedPrune(strands)))), repeated until nothing changes (at most ``rounds`` times); then
strandcap's crossing swap and, where a preset asks, the drop of isolated short traces.

EnclosedPrune removes a strand when nearly all of it runs along one longer strand: its points
lie within ``enclosed_mm`` of that strand, with consistent tangents (< ``enclosed_deg``), in
monotonic order along it (projection monotonicity).

Two ends link when they are within ``link_mm``, their outward tangents are nearly opposite
(< ``angle_deg`` from anti-parallel) and the gap continues both strands (the gap direction is
within ``angle_deg`` of each outward tangent). Pairs are taken greedily by a score mixing gap
length, bending and lateral offset (how far each end lies beside the other's tangent line), each
end at most once (one-to-one), so a crossing cannot be bridged twice.
Junction clean-up (the paper's "crossing-aware junction cleanup" in TipLink) re-pairs a strand
end that meets another strand's middle where that strand kinks: the end takes the straighter
continuation, the kinked strand keeps its other piece. OverlapMerge fuses two strands whose ends
run along each other (same proximity, tangent and
monotonicity tests), keeping the longer strand plus the shorter one's remainder.
The crossing swap exchanges two strands' pieces beyond a point where they touch when each
then continues its own turning: a path that changed hairs at a shallow crossing or at a
tangential contact of curved hairs, where no strand ends, so that no end test sees it.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numba
import numpy as np
from scipy.spatial import cKDTree

from strandcap.core import Strands, polyline
from strandcap.geometry.point_grid import PointGrid, ball_pairs, nearest_within


@dataclass
class StitchConfig:
    """TipLink parameters (mm, degrees).

    Attributes:
        link_mm: largest gap bridged between two ends. Chosen: 2 mm, twice the length of a
            typical missing stretch of stage I (1-2 mm) plus the ends' recession. Against
            1.2 mm (the value before 2026-12-18) on stage-I-like input: long beard SC at
            1 mm / 90 deg 0.934 -> 0.938 (5,000 strands) and 0.898 -> 0.902 (33,500), dense
            beard 0.980 -> 0.981, mustache and stubble unchanged (bench_tracing; the paper
            gives no value). Beards and mustaches link over 3 mm (``STITCH_PRESETS``).
            Coarse footprints raise it further (``adapt_to_footprint``).
        coarse_link_mm: the least gap linked at coarse pixel footprints, where
            ``adapt_to_footprint`` links over ``max(coarse_link_mm, 10 px)``; 0 takes
            ``link_mm``. It lets a region link further on resolved hairs than where a pixel
            spans several: beards link over 3 mm at fine footprints but keep the 2 mm floor on
            coarse ones. There 3 mm is mixed: on the 256-px beard demo (0.22 mm pixels, a 2.2 mm
            link with the floor) F1 / SC at 0.5 mm 0.936 / 0.809 -> 0.931 / 0.808, at 1 mm /
            90 deg 0.992 / 0.969 -> 0.993 / 0.971, 802 -> 729 strands for 613 (twenty-seventh
            session; in the fifteenth, with older stitching, F1 0.927 -> 0.917).
        enclosed_mm, enclosed_deg, enclosed_fraction: EnclosedPrune drops a strand whose
            points lie (this fraction of them) within enclosed_mm of one longer strand, with
            tangents within enclosed_deg and in monotonic order along it. OverlapMerge's runs
            use the same test. Within enclosed_mm of the strand's segments: until 2026-12-18 a
            point counted as covered when a vertex of the longer strand lay within enclosed_mm
            plus half the longest segment of the whole groom, 0.29-0.40 mm for 0.15 mm on
            traced strands, and more as the rounds' joins grew the longest segment. That pruned
            and merged strands that run on a neighbouring hair 0.15-0.4 mm aside, the spacing of
            brow and beard hairs. Stage-I-like SC rose on every groom: eyebrow 0.782 / 0.856 /
            0.963 -> 0.807 / 0.875 / 0.967 (1,525 -> 1,609 strands for 2,400 hairs), dense beard
            0.940 / 0.984 / 0.986 -> 0.945 / 0.985 / 0.987 (18,782 -> 19,861 strands for 20,000;
            hair length 0.98x -> 1.03x the GT's), eyelash 0.988 -> 0.989, long beard (5,000)
            0.938 -> 0.939 at the loosest threshold (benchmarks/HISTORY.md, twenty-first session).
        min_overlap_points: OverlapMerge fuses two strands whose ends run together over at
            least this many points.
        overlap_neighbours: the overlap tests look at each point's this many nearest points
            (itself and its own strand's included) within reach. 12, the value every figure in
            benchmarks/HISTORY.md was measured with: on the eyebrow demo, taking every point
            within reach pruned to 5,969 strands and F1 / SC 0.889 / 0.778, against 7,606 and
            0.903 / 0.783 (dense coarse traces hold many near-duplicates, and the nearer ones
            are the better aligned). That was with the vertex test ``enclosed_mm`` describes;
            with the exact test, 32 scores as 12 to the digit on the stage-I-like grooms.
        min_change_fraction: stop early once a round changes fewer than this fraction of the
            strands (later rounds only touch a handful and cost as much as the first; on the
            eyebrow demo 0.01 instead of 0.001 gave the same F1/SC in a third of the time).
        angle_deg: largest bend allowed across a link.
        corner_deg: across a gap of at most ``corner_mm``, a link may bend by up to this
            instead (strandcap's; at most ``angle_deg`` counts as off). A hair that turns
            sharply, as a long beard's does where it lies down on the skin or the hair below,
            leaves the tracer's cone at the corner: the path stops before it and the hair
            beyond is traced as another strand, whose end lies about a step or two from this
            one's at a bend of 35-90 deg. Over a short gap such a bend is the hair's own corner;
            over a long one it is as likely a neighbour's end, and the points that fill the
            gap lie off any hair. See ``STITCH_PRESETS`` for the values measured.
        corner_mm: the longest gap that ``corner_deg`` applies across.
        link_lateral_mm: TipLink's score adds the two ends' mean lateral offset (the distance of
            each end from the other's tangent line) in units of this. Without it the score saw
            only gap length and bending, so across a hair's missing stretch the end of a
            parallel neighbour 0.1-0.2 mm aside (the spacing of brow hairs) scored as well as
            the collinear end of the hair itself, or better when nearer. 0.1 mm, about the
            spacing of neighbouring hairs (0.05 and 0.2 mm scored the same): stage-I-like
            eyebrow SC 0.785 / 0.860 / 0.965 -> 0.801 / 0.873 / 0.968, dense beard 0.941 / 0.986
            / 0.987 -> 0.945 / 0.987 / 0.988, long beard 5,000 0.881 / 0.944 / 0.951 -> 0.885 /
            0.945 / 0.952; the eyelash unchanged (bench_tracing, seventeenth session). Extending
            each end along its own curvature instead of its tangent scored lower (0.965 on the
            eyebrow: the curvature of a traced end is too noisy). 0: off (the score before).
        handover_lateral_mm: strandcap's option for one strand per hair (0: off, the default).
            A link whose ends lie more than this beside each other's tangent lines is not made
            when no third strand runs on along either end's outward line (see
            ``handover_reach_mm``): then both ends are where hairs end, and the link would hand
            one hair over to the next, joining two hairs end to end into one strand. SC does
            not see such joins (:mod:`strandcap.eval.chaining`) and buys a little of its score
            with them. 0.3 mm, against off: on the eyebrow demo's stage I output at 1024 px (the
            paper's pixel size) chained strands 17.9% -> 8.7% (357 -> 403 strands for 524
            hairs, length W1 4.35 -> 3.01 mm) at F1 / SC 0.876 / 0.779, 0.954 / 0.854, 0.996 /
            0.960 -> 0.882 / 0.772, 0.959 / 0.852, 0.996 / 0.960; on the stage-I-like eyebrow
            22.2% -> 14.4% at SC 0.782 / 0.856 / 0.963 -> 0.777 / 0.852 / 0.960. A TipLink reach
            of 2 mm instead of 3 costs more SC for less (benchmarks/HISTORY.md, nineteenth
            session). At 512 px stage I leaves more gaps: 8.0% -> 5.3%, but 587 strands for 524
            hairs and SC at 0.5 mm 0.931 -> 0.924, so it stays off by default.
        handover_reach_mm: how far beyond an end its outward line is looked along (four
            points, up to this far) for a third strand running on along it.
        handover_mm: ... within this of each point, within 20 deg of the line; two of the four
            points make it a strand running on.
        tangent_mm: how far back from an end its outward tangent is measured.
        rounds: repeat until no link is made, at most this often (paper: 30).
        junction_mm: junction clean-up (the paper's "crossing-aware junction cleanup" in
            TipLink): an end of strand B within this of an interior point j of strand A, where
            A kinks, takes over A's piece beyond j when B runs into it straighter than A does;
            A keeps its other piece, which now ends at j. It undoes a path that turned onto a
            crossing hair while that hair's own strand ended there. 0 turns it off.
        junction_margin_mm: j must lie at least this far from both of A's ends (both pieces
            are real strands, not a ragged end that TipLink and OverlapMerge handle).
        junction_window_mm: the directions at j (A's two pieces) and at B's end are measured
            over this length, and B must be at least this long. 1 mm (1.5 mm until the
            thirty-third session): nearer the junction, and strands down to 1 mm long take part,
            where brow hairs are short and cross often. Paired against 1.5 mm (``bench_tracing.py
            arms``), SC at the region's three thresholds: ten stage-I-like brows +0.0040 /
            +0.0025 / +0.0004 (ahead on 10 / 10 / 8), three calibrated to stage I +0.0063 /
            +0.0036 / +0.0007 (3 / 3 / 3), the three demo brows' real stage I output +0.0030 /
            +0.0017 / +0.0007; dense beard +0.0008 / +0.0001 / +0.0001, long beard (33,500
            hairs, two grooms) +0.0019 / +0.0006 / +0.0006; eyelash, mustache and stubble
            within 0.0002. F1 moved by at most 0.0004 and the share of hair traced twice
            (``strandcap.eval.doubling``) not at all. 0.75 mm gained more on the stage-I-like
            brows but lost 0.0012 at 0.5 mm on the demo brows; 1.25 mm gained less.
        junction_angle_deg: largest turn from B's end into the piece it takes.
        junction_gain_deg: A's own turn at j must exceed B's turn by at least this much.
        junction_ahead_mm: B's end also meets an interior point j of A that lies ahead of it,
            up to this far along its outward tangent and within ``junction_ahead_lateral_mm``
            of that line; the same kink and turn tests decide, and the gap is filled as a link
            fills it (strandcap's; 0: only the ``junction_mm`` ball). Where two brow hairs merge
            at a shallow angle, the path on one often goes on along the other, while the other
            hair's own strand stops 0.3-1.5 mm short of the merge, pointing at it, outside the
            ball. See ``STITCH_PRESETS`` for the values measured.
        junction_ahead_lateral_mm: how far beside the end's outward line j may lie (strandcap's;
            0.1 mm, measured at ``STITCH_PRESETS``).
        swap_mm: crossing swap (strandcap's, after the rounds): where two strands touch
            (a point of one within this of the other's line) away from their ends, their
            pieces beyond the contact are exchanged when that continues each strand more
            smoothly. It undoes a path that changed hairs where two hairs touch: at a shallow
            crossing, or where two curved hairs meet tangentially (eyelashes), which no end
            test sees because both strands go on. 0 turns it off.
        swap_window_mm: each strand's direction and turning on either side of the contact
            are measured over two chords of half this length.
        swap_gain_deg: the exchange must lower the summed misprediction (the angle between
            the chord a piece's own turning predicts and the chord the other piece starts
            with, both ways across the contact) by at least this much.
        swap_angle_deg: largest misprediction allowed in the exchanged strands.
        isolated_length_mm: after the rounds, a strand shorter than this with no point of
            another strand within ``isolated_mm`` of any of its points is dropped: a path
            traced along one stray Gaussian (a floater, whose needle alone is up to ~0.6 mm
            long), where a real fragment of hair lies among its neighbours' strands. Dropping
            short traces outright instead loses the fragments TipLink joins (eyelash SC at
            0.5 mm 0.973 against 0.984 with every trace under 0.8 mm dropped). 0: off.
        isolated_mm: how near another strand a short strand must come to be kept.
        hook_mm: hook join (strandcap's; 0: off): an end of strand B within ``hook_ball_mm`` of
            a point j of strand A that lies at most this far from one of A's ends, where B
            runs on into A's long piece (within ``hook_angle_deg``, and straighter by
            ``junction_gain_deg`` than into A's short piece, the hook), is joined to the long
            piece and the hook is dropped. Where a hair turns sharply, the path traced from
            one side overshoots the corner by a step or a few while the hair's other piece,
            traced from the other side, ends on it: a lash whose root piece goes down from the
            lid and then curls out is left as a 0.6-1 mm stub at the lid beside a lash whose
            root floats at the bend. The two ends lie side by side, so TipLink's gap test (the
            gap must run on from both ends) cannot see it, and junction clean-up wants j at
            least ``junction_margin_mm`` from A's ends. Off where junction clean-up is
            (``junction_mm`` 0, as at coarse footprints). See ``STITCH_PRESETS``.
        hook_angle_deg: largest turn from B's end into A's long piece.
        hook_stub_mm: B must be at most this long (0: any length).
        hook_ball_mm: B's end must lie within this of j (0: ``junction_mm``).
    """

    link_mm: float = 2.0
    coarse_link_mm: float = 0.0
    angle_deg: float = 30.0
    corner_deg: float = 0.0
    corner_mm: float = 1.0
    link_lateral_mm: float = 0.1
    handover_lateral_mm: float = 0.0
    handover_reach_mm: float = 1.2
    handover_mm: float = 0.1
    tangent_mm: float = 0.6
    rounds: int = 30
    enclosed_mm: float = 0.15
    enclosed_deg: float = 20.0
    enclosed_fraction: float = 0.9
    min_overlap_points: int = 3
    min_change_fraction: float = 0.01
    overlap_neighbours: int = 12
    junction_mm: float = 0.3
    junction_margin_mm: float = 1.0
    junction_window_mm: float = 1.0
    junction_angle_deg: float = 15.0
    junction_gain_deg: float = 8.0
    junction_ahead_mm: float = 0.0
    junction_ahead_lateral_mm: float = 0.1
    swap_mm: float = 0.06
    swap_window_mm: float = 2.0
    swap_gain_deg: float = 5.0
    swap_angle_deg: float = 15.0
    isolated_length_mm: float = 0.0
    isolated_mm: float = 1.0
    hook_mm: float = 0.0
    hook_angle_deg: float = 60.0
    hook_stub_mm: float = 0.0
    hook_ball_mm: float = 0.0


#: Region presets: every region links over 2 mm (the default; on the brows and lashes, where a
#: missing stretch of stage I is a large part of a hair, 2 mm against 1.2 mm raised the
#: synthetic eyebrow's SC at 0.5 mm from 0.931 to 0.937 and the eyelash's from 0.978 to 0.980,
#: bench_tracing). Eyelashes drop isolated traces under 1 mm:
#: stray Gaussians in the air around sparse lashes grounded into short strands (F1 at 0.5 mm
#: 0.992 -> 0.995, SC unchanged); elsewhere it was not measured, and stubble's hairs are short.
#: Eyebrows link over 3 mm since the tracer's step shift limit (``TraceConfig.max_shift_mm``)
#: ends a path at its hair's gap: stage-I-like eyebrow SC at 0.5 mm 0.962 -> 0.965 (4 mm: 0.966
#: with F1 0.958 against 0.963 at 0.2 mm), with the 25 deg cone (see ``TRACE_PRESETS``).
#: Beards and mustaches link over 3 mm too (the paper gives no value). Same traced strands, SC
#: at 1 mm / 90 deg (twenty-sixth and twenty-seventh sessions, lengths counted finely): dense
#: beard seeds 0-2 0.9907 / 0.9905 / 0.9901 -> 0.9915 / 0.9914 / 0.9910 (F1 at 0.5 mm
#: 0.0002-0.0004 lower), long beard (5,000) 0.9428 -> 0.9465, mustache seeds 0-1 0.9942 / 0.9953
#: -> 0.9945 / 0.9954 (F1 unchanged or higher), the real beard demo at 512 px 0.991 -> 0.993.
#: Their floor at coarse footprints stays 2 mm (``coarse_link_mm``). Stubble keeps 2 mm: its
#: hairs are 1-3 mm, and 3 mm changed none of its strands (seed 0).
#: Eyelashes link across a sharp corner (``corner_deg`` 60 over at most 0.5 mm): a lash that
#: kinks by 35-52 deg within its first 0.7 mm, where the lid pushes it out, was traced as a
#: root stub and the rest, which TipLink's 30 deg refused to join. Same traced strands,
#: the four stage-I-like lash grooms (means; twenty-ninth session): F1 / SC 0.9716 / 0.9509,
#: 0.9911 / 0.9738, 0.9974 / 0.9905 -> 0.9726 / 0.9512, 0.9917 / 0.9745, 0.9975 / 0.9913
#: (45 deg 0.9909 at 0.5 mm; 75 deg, or 0.7 mm, as 60 deg / 0.5 mm). The other presets leave it
#: off. On the long beard (5,000 hairs), whose hairs bend sharply where they lie down,
#: 60 deg over 1.5 mm raised SC 0.8763 / 0.9401 / 0.9465 -> 0.8836 / 0.9496 / 0.9559 with F1
#: unchanged (the 33,500-hair long beard of ``bench_tracing.py scale``, through the CLI with
#: ``--set``: 0.929 -> 0.932 at 1 mm / 90 deg). On the dense beard (three grooms) it cost F1 at
#: 0.5 mm 0.9971 -> 0.9949 and SC at 1 mm / 90 deg 0.9915 -> 0.9912: most of its candidate
#: pairs join two hairs' ends. Requiring both strands 4 mm long kept that loss; requiring the gap
#: to run between the two ends' tangents (a planar bend) cut it to F1 0.9964 but halved the
#: long beard's gain and cost the eyelash. So beards keep it off: ``--set
#: tracing.stitch.corner_deg=60 --set tracing.stitch.corner_mm=1.5`` turns it on for a long
#: beard. The eyebrow lost with it (60 deg / 0.5 mm: SC at 0.5 mm 0.9802 -> 0.9796).
#: Eyebrows look 2.5 mm ahead of an end for a junction (``junction_ahead_mm``, within 0.1 mm
#: of its line) and swap within 0.09 mm (``swap_mm``). On the five stage-I-like brow grooms
#: SC at 0.1 / 0.2 / 0.5 mm rose from 0.8336 / 0.9051 / 0.9802 to 0.8362 / 0.9079 / 0.9811 at
#: an unchanged F1, and on the demo brows' own stage I output (four runs, three grooms) the
#: look ahead gained at 0.1 mm on every run (0.15 mm beside the line gained more on the
#: grooms but lost on a demo). The look ahead was mixed on the beards and the eyelash, and the
#: wider swap changed nothing on the beards, so they keep 0 and 0.06 mm. A 15 deg tracer
#: cone gained on the grooms but lost on every demo brow, so the brows keep 20 deg.
#: Eyelashes: junction ball 0.2 mm, swap 0.09 mm, links bending up to 35 deg, and the tracer's
#: tau_a at 30 deg (``TRACE_PRESETS``). Chosen on the four ``subjects`` lash grooms (SC at 0.5
#: mm 0.9913 -> 0.9922) and checked on eight others (0.9905 -> 0.9908) and on eight calibrated
#: to stage I (0.9952 -> 0.9954), F1 as high or higher. Lateral weighting gained on the clean
#: grooms but cost F1 on the calibrated ones, so lashes keep it off. Every arm's figures:
#: benchmarks/HISTORY.md, thirtieth session.
#: Eyelashes also join a root stub to the strand that overshot its corner (``hook_mm`` 0.2,
#: stubs up to 1.5 mm): 2-5 lashes a groom were left as a 0.6-1 mm stub at the lid beside a
#: strand whose root floated at the bend. Twelve stage-I-like lash grooms, paired against off:
#: SC +0.0005 / +0.0007 / +0.0005 (ahead on 9 / 8 / 11), eight calibrated to stage I +0.0012 /
#: +0.0012 / +0.0009 (6 / 7 / 8), F1 higher at every threshold, strands 1.023x -> 1.014x the
#: GT's. Hooks of 0.3 mm, stubs of 1.0-2.0 mm and turns of 45 or 75 deg gained 0.0000-0.0016,
#: none more on both sets; on the brows it lost (0.3 mm, stubs to 1.2 mm: -0.0015 at 0.5 mm),
#: so they keep it off (benchmarks/HISTORY.md, thirty-fourth session).
#: Beards join hooks too, of up to 0.3 mm (about one tracing step) with B's end within 0.1 mm
#: of the corner (``hook_ball_mm``) and no limit on B's length: where a long beard's hair lies
#: down on the skin, the path from one side overshoots the corner. Paired against off, SC at
#: the three thresholds: long beard of 5,000 hairs (two grooms) +0.0014 / +0.0023 / +0.0022 (2 /
#: 2 / 2), strands 1.134x -> 1.118x the GT's; the 4.2M-Gaussian long beard (33,500 hairs)
#: +0.0000 / +0.0005 / +0.0005; dense beard (three) +0.0002 / +0.0003 / +0.0002 (3 / 3 / 2); F1
#: within 0.0001. A 0.15 mm ball gained more on the 5,000 hairs (+0.0032 at 1 mm / 90 deg) but
#: lost 0.0010 at 0.5 mm on the 33,500; the beards' 0.3 mm junction ball gained +0.0043 there and
#: lost 0.0049 on the dense beard; hooks of 0.45-0.9 mm, or 45 deg, lost on the dense beard. The
#: mustache keeps it off (+0.0001 / 0 / 0 with 0.1 mm, -0.0009 / 0 / +0.0001 with 0.15 mm).
STITCH_PRESETS = {
    "eyebrow": StitchConfig(link_mm=3.0, junction_ahead_mm=2.5, swap_mm=0.09),
    "eyelash": StitchConfig(
        hook_mm=0.2,
        hook_stub_mm=1.5,
        isolated_length_mm=1.0,
        corner_deg=60.0,
        corner_mm=0.5,
        angle_deg=35.0,
        junction_mm=0.2,
        swap_mm=0.09,
    ),
    "beard": StitchConfig(link_mm=3.0, coarse_link_mm=2.0, hook_mm=0.3, hook_ball_mm=0.1),
    "mustache": StitchConfig(link_mm=3.0, coarse_link_mm=2.0),
    "stubble": StitchConfig(),
}


def end_tangents(s: Strands, tangent_mm: float):
    """Outward unit tangents at both ends: ``(head (S, 3), tail (S, 3))``."""
    heads, tails = [], []
    p = s.points.astype(np.float64)
    o = s.offsets
    # index of the point ~tangent_mm in from each end (vectorised via cumulative arc length)
    c = polyline.cumulative_arc_length(s.points, o)
    L = c[o[1:] - 1]
    base = np.zeros(s.n_strands)
    np.cumsum(L[:-1] + 1.0, out=base[1:])
    key = c + np.repeat(base, s.counts)
    ih = np.searchsorted(key, base + np.minimum(tangent_mm, L), side="left")
    it = np.searchsorted(key, base + np.maximum(L - tangent_mm, 0.0), side="right") - 1
    ih = np.clip(ih, o[:-1] + 1, o[1:] - 1)
    it = np.clip(it, o[:-1], o[1:] - 2)
    heads = p[o[:-1]] - p[ih]
    tails = p[o[1:] - 1] - p[it]
    for t in (heads, tails):
        t /= np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-12)
    return heads, tails


def strand_ends(s: Strands, tangent_mm: float) -> tuple[np.ndarray, np.ndarray]:
    """Both ends of every strand as one array, end ``e = 2 * strand + (0 head, 1 tail)``:
    positions ``(2S, 3)`` and outward unit tangents ``(2S, 3)`` measured over ``tangent_mm``."""
    head_t, tail_t = end_tangents(s, tangent_mm)
    n = s.n_strands
    pos = np.empty((2 * n, 3))
    out = np.empty((2 * n, 3))
    pos[0::2], pos[1::2] = s.roots, s.tips
    out[0::2], out[1::2] = head_t, tail_t
    return pos, out


def link_candidates(
    pos: np.ndarray,  # [E, 3] end positions
    out: np.ndarray,  # [E, 3] outward unit tangents
    link_mm: float,
    angle_deg: float,
    chunk: int = 1 << 14,
) -> tuple[np.ndarray, np.ndarray]:
    """End pairs ``(a < b)`` a TipLink may join: within ``link_mm``, the gap within
    ``angle_deg`` of both outward tangents (the strands run into each other) and the tangents
    within ``angle_deg`` of anti-parallel.

    Each end looks only inside the smallest ball enclosing its cone (apex at the end, axis
    along its tangent, half-angle ``angle_deg``, length ``link_mm``), and the ends are taken
    in chunks with the tests applied at once, so memory follows the surviving pairs, not all
    pairs within the gap (an 8 mm gap over a dense brow held 20 GB of those)."""
    e = len(pos)
    empty = (np.zeros(0, np.int64), np.zeros(0, np.int64))
    if e < 2:
        return empty
    cos_max = np.cos(np.radians(angle_deg))
    if cos_max > 0.5:  # the ball through the apex and the cone's rim
        shift = radius = link_mm / (2.0 * cos_max)
    else:  # wide cones: the whole ball around the end is smaller
        shift, radius = 0.0, link_mm
    tree = cKDTree(pos)
    found_a, found_b = [], []
    for lo in range(0, e, chunk):
        hi = min(lo + chunk, e)
        centers = pos[lo:hi] + shift * out[lo:hi]
        a, b = ball_pairs(tree, centers, radius * (1 + 1e-9) + 1e-9)
        if not len(a):
            continue
        a += lo
        # each valid pair lies in both ends' cones, so it is found from both: keep a < b
        ok = a < b
        a, b = a[ok], b[ok]
        ok = _links_continue(pos, out, a, b, link_mm, cos_max)
        found_a.append(a[ok])
        found_b.append(b[ok])
    if not found_a:
        return empty
    return np.concatenate(found_a), np.concatenate(found_b)


def link_candidates_reference(pos, out, link_mm, angle_deg) -> tuple[np.ndarray, np.ndarray]:
    """All pairs within ``link_mm`` (``cKDTree.query_pairs``), then the tests of
    :func:`link_candidates`: the plain version it is tested against."""
    pairs = cKDTree(pos).query_pairs(link_mm, output_type="ndarray")
    if not len(pairs):
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    a, b = pairs[:, 0], pairs[:, 1]
    ok = _links_continue(pos, out, a, b, link_mm, np.cos(np.radians(angle_deg)))
    return a[ok], b[ok]


def _links_continue(pos, out, a, b, link_mm: float, cos_max: float) -> np.ndarray:
    """Which end pairs ``(a, b)`` may link: gap within ``link_mm``, tangents anti-parallel and
    the gap along both outward tangents, each within ``arccos(cos_max)``."""
    gap = pos[b] - pos[a]
    dist = np.linalg.norm(gap, axis=1)
    g = gap / np.maximum(dist, 1e-12)[:, None]
    anti = -np.sum(out[a] * out[b], 1)  # 1 when the strands continue each other
    along_a = np.where(dist > 1e-9, np.sum(g * out[a], 1), 1.0)
    along_b = np.where(dist > 1e-9, -np.sum(g * out[b], 1), 1.0)
    return (dist <= link_mm) & (anti > cos_max) & (along_a > cos_max) & (along_b > cos_max)


def tip_link_round(s: Strands, cfg: StitchConfig) -> tuple[Strands, int]:
    """One TipLink round: ``(stitched strands, number of links made)``."""
    multi = s.counts >= 2
    if multi.sum() < 2:
        return s, 0
    n = s.n_strands
    pos, out = strand_ends(s, cfg.tangent_mm)
    valid = np.repeat(multi, 2)
    idx = np.flatnonzero(valid)
    a, b = link_candidates(pos[idx], out[idx], cfg.link_mm, cfg.angle_deg)
    if cfg.corner_deg > cfg.angle_deg and cfg.corner_mm > 0:  # and sharper bends over short gaps
        ca, cb = link_candidates(pos[idx], out[idx], min(cfg.corner_mm, cfg.link_mm), cfg.corner_deg)
        pair = np.unique(np.r_[a * len(idx) + b, ca * len(idx) + cb])
        a, b = pair // len(idx), pair % len(idx)
    a, b = idx[a], idx[b]
    keep = (a // 2) != (b // 2)
    a, b = a[keep], b[keep]
    if not len(a):
        return s, 0
    # a fixed pair order, so ties in the score break the same way on every run
    order = np.lexsort((b, a))
    a, b = a[order], b[order]
    gap = pos[b] - pos[a]
    dist = np.linalg.norm(gap, axis=1)
    anti = -np.sum(out[a] * out[b], 1)  # 1 when the strands continue each other
    score = dist / cfg.link_mm + (1.0 - anti)
    beside = 0.5 * (
        np.linalg.norm(np.cross(gap, out[a]), axis=1)  # b's end from a's tangent line
        + np.linalg.norm(np.cross(gap, out[b]), axis=1)
    )
    if cfg.link_lateral_mm > 0:
        score += beside / cfg.link_lateral_mm
    if cfg.handover_lateral_mm > 0:
        suspect = np.flatnonzero(beside > cfg.handover_lateral_mm)
        if len(suspect):
            loose = ~_continued(s, pos, out, a[suspect], b[suspect], cfg)
            score[suspect[loose]] = np.inf  # both ends are hair ends: not one hair's gap
    order = np.argsort(score, kind="stable")
    partner = np.full(2 * n, -1)
    for k in order.tolist():  # greedy one-to-one matching over candidate pairs
        ea, eb = a[k], b[k]
        if not np.isfinite(score[k]):
            break  # the rest are forbidden too (sorted last)
        if partner[ea] < 0 and partner[eb] < 0:
            partner[ea], partner[eb] = eb, ea
    links = int((partner >= 0).sum() // 2)
    return _assemble(s, partner), links


def _continued(s: Strands, pos, out, a, b, cfg: StitchConfig) -> np.ndarray:
    """``(K,)`` bool per end pair ``(a[k], b[k])``: whether a third strand (neither end's own)
    runs on along either end's outward line, within ``handover_mm`` of it and within 20 deg of
    it, at two or more of four points up to ``handover_reach_mm`` beyond the end. Where neither
    line goes on, both ends are where hairs end: a link would hand one hair over to another."""
    # strands resampled as finely as the probe radius, so a probe between two vertices of a
    # strand still finds it (traced strands step 0.1-0.3 mm)
    r = s.resample(spacing=cfg.handover_mm)
    pts = np.asarray(r.points, np.float64)
    tan = r.tangents()
    sid = np.repeat(np.arange(r.n_strands), r.counts)
    tree = cKDTree(pts)
    steps = np.linspace(0.25, 1.0, 4) * cfg.handover_reach_mm
    cos_max = np.cos(np.radians(20.0))
    found = np.zeros(len(a), bool)
    k_near = 16
    for end, other in ((a, b), (b, a)):
        probe = pos[end][:, None, :] + steps[None, :, None] * out[end][:, None, :]  # [K, 4, 3]
        dist, idx = tree.query(probe.reshape(-1, 3), k=k_near, distance_upper_bound=cfg.handover_mm)
        ok = np.isfinite(dist)
        idx = np.where(ok, idx, 0)
        own = np.repeat(end // 2, len(steps))[:, None]
        partner = np.repeat(other // 2, len(steps))[:, None]
        along = np.abs(np.einsum("pkd,pd->pk", tan[idx], np.repeat(out[end], len(steps), axis=0)))
        ok &= (sid[idx] != own) & (sid[idx] != partner) & (along >= cos_max)
        hits = ok.any(1).reshape(len(end), len(steps)).sum(1)
        found |= hits >= 2
    return found


def _assemble(s: Strands, partner: np.ndarray) -> Strands:
    """Join strands along end links into chains (cycles are cut at one link)."""
    n = s.n_strands
    used = np.zeros(n, bool)
    chains = []
    ends_free = [i for i in range(n) if partner[2 * i] < 0 or partner[2 * i + 1] < 0]
    for start in ends_free + list(range(n)):
        if used[start]:
            continue
        # walk from the free end (or any end for a cycle)
        enter = 0 if partner[2 * start] < 0 else (1 if partner[2 * start + 1] < 0 else 0)
        chain, cur, end_in = [], start, enter
        while cur >= 0 and not used[cur]:
            used[cur] = True
            forward = end_in == 0  # entered at the head: keep order
            chain.append((cur, forward))
            exit_end = 2 * cur + (1 if forward else 0)
            nxt = partner[exit_end]
            if nxt < 0:
                break
            cur, end_in = nxt // 2, nxt % 2
        chains.append(chain)
    seg = polyline.segment_lengths(s.points, s.offsets)
    spacing = float(np.median(seg)) if len(seg) else 0.0
    polys = []
    for chain in chains:
        parts = [s.strand(i) if fwd else s.strand(i)[::-1] for i, fwd in chain]
        if spacing > 0:
            parts = _fill_gaps(parts, spacing)
        polys.append(np.concatenate(parts))
    return Strands.from_list(polys)


def _fill_gaps(parts: list[np.ndarray], spacing: float) -> list[np.ndarray]:
    """Points on the straight link between consecutive parts, ``spacing`` mm apart (the
    geometry is unchanged; the joined strand stays evenly sampled, so that the overlap tests,
    whose reach grows with the longest segment, stay as tight as the tracing step)."""
    out = [parts[0]]
    for p in parts[1:]:
        a, b = out[-1][-1], p[0]
        n = int(np.ceil(np.linalg.norm(b - a) / spacing - 0.5))
        if n > 1:
            t = (np.arange(1, n) / n)[:, None]
            out.append((a + t * (b - a)).astype(p.dtype))
        out.append(p)
    return out


def _overlap_reach(s: Strands, cfg: StitchConfig) -> float:
    """Search radius of the overlap tests: ``enclosed_mm`` plus half the longest segment (a
    point within enclosed_mm of a polyline lies that close to one of its vertices)."""
    seg = polyline.segment_lengths(s.points, s.offsets)  # within strands only
    return cfg.enclosed_mm + 0.5 * (float(seg.max()) if len(seg) else 0.0)


def _overlap_runs(s: Strands, cfg: StitchConfig, reach: float | None = None):
    """Where each strand runs along a longer one (proximity among each point's nearest
    ``cfg.overlap_neighbours`` within the overlap reach, tangents
    within ``enclosed_deg``). Per (short, long) pair, sorted by (short, long): the number of
    covered points of the short strand, its first/last covered point, the matching positions
    on the long strand (each covered point's closest point there), and whether those positions
    are monotonic (projection monotonicity). None if no pair. A point is covered by a longer
    strand when it lies within ``enclosed_mm`` of that strand's segments at one of the point's
    nearest few; ``reach``, the radius they are searched in, mm (default :func:`_overlap_reach`
    of ``s``; :func:`stitch` fixes it for a whole run).

    One compiled pass per strand over a :class:`PointGrid` of all points (the nearest
    ``cfg.overlap_neighbours`` within reach), in threads; :func:`_overlap_runs_reference` is
    the plain numpy version."""
    if cfg.overlap_neighbours < 1:
        raise ValueError(f"overlap_neighbours must be at least 1, got {cfg.overlap_neighbours}")
    if s.n_strands < 2:
        return None
    pts = np.ascontiguousarray(s.points, np.float64)
    tan = np.ascontiguousarray(s.tangents(), np.float64)
    sid = np.repeat(np.arange(s.n_strands), s.counts)
    length = s.arc_lengths().astype(np.float64)
    reach = _overlap_reach(s, cfg) if reach is None else float(reach)
    grid = PointGrid(pts, reach)
    if _crowded(grid, cfg.overlap_neighbours):
        # the nearest few of a crowded point lie within a shell or two of half-reach cells
        grid = PointGrid(pts, 0.5 * reach)
    cos_t = float(np.cos(np.radians(cfg.enclosed_deg)))
    cells = grid.arrays()
    args = (pts, tan, sid, s.offsets.astype(np.int64), length, reach * reach, cfg.enclosed_mm**2, cos_t)
    args += (int(cfg.overlap_neighbours), cells)
    # the compiled chunks release the GIL: threads share the strands in contiguous ranges
    workers = numba.get_num_threads()
    bounds = np.linspace(0, s.n_strands, 8 * workers + 1).astype(np.int64)
    with ThreadPoolExecutor(workers) as pool:
        parts = list(pool.map(lambda lo, hi: _overlap_chunk(lo, hi, *args), bounds[:-1], bounds[1:]))
    rec = np.concatenate(parts)
    if not len(rec):
        return None
    count = rec[:, 2]
    return {
        "short": rec[:, 0],
        "long": rec[:, 1],
        "count": count,
        "s_first": rec[:, 3],
        "s_last": rec[:, 4],
        "t_first": rec[:, 5],
        "t_last": rec[:, 6],
        "monotonic": rec[:, 7] >= 0.9 * np.maximum(count - 1, 1),
    }


def _crowded(grid: PointGrid, n_nearest: int) -> bool:
    """Whether a point's own reach-sized cell holds, on average, over twice ``n_nearest``
    points: then the ball of half the reach around it (half a cell's volume) holds the nearest
    ``n_nearest``, and a grid of half-reach cells finds them after one shell. Sparser sets keep
    reach-sized cells, whose 3^3 block is fewer lookups (the dense eyebrow demo: 267 points
    within reach, 1.6 s a call with reach cells, 1.0 s with half-reach ones; the sparse long
    beard: 5.5 s and 12.3 s)."""
    counts = np.diff(grid.cell_start).astype(np.float64)
    return float((counts**2).sum()) > 2.0 * n_nearest * max(float(counts.sum()), 1.0)


@numba.njit(cache=True, nogil=True)
def _overlap_chunk(a_lo, a_hi, pts, tan, sid, offsets, length, r2, e2, cos_t, n_nearest, grid):
    """Strands ``a_lo..a_hi - 1`` (one thread's share): for each point, the closest point of
    every longer strand within reach with tangents within ``cos_t``, reduced per pair in the
    short strand's point order. Rows ``(A, B, count, s_first, s_last, t_first, t_last,
    max(up, down))``, sorted by (A, B)."""
    rec = np.empty((1024, 8), np.int64)
    n = 0
    for a_id in range(a_lo, a_hi):
        pb, pc = _overlap_strand(a_id, pts, tan, sid, offsets, length, r2, e2, cos_t, n_nearest, grid)
        if n + len(pb) > rec.shape[0]:
            grown = np.empty((2 * (n + len(pb)), 8), np.int64)
            grown[:n] = rec[:n]
            rec = grown
        srt = np.argsort(pb)
        for w in range(len(pb)):
            x = srt[w]
            rec[n, 0], rec[n, 1], rec[n, 2] = a_id, pb[x], pc[x, 0]
            rec[n, 3], rec[n, 4], rec[n, 5], rec[n, 6] = pc[x, 1], pc[x, 2], pc[x, 3], pc[x, 4]
            rec[n, 7] = max(pc[x, 5], pc[x, 6])
            n += 1
    return rec[:n].copy()


@numba.njit(cache=True, inline="always")
def _segment_d2(px, py, pz, pts, i, j):
    """Squared distance from p to the segment ``pts[i]``-``pts[j]``."""
    ax, ay, az = pts[i, 0], pts[i, 1], pts[i, 2]
    ux, uy, uz = pts[j, 0] - ax, pts[j, 1] - ay, pts[j, 2] - az
    wx, wy, wz = px - ax, py - ay, pz - az
    den = ux * ux + uy * uy + uz * uz
    t = 0.0 if den <= 0 else min(max((wx * ux + wy * uy + wz * uz) / den, 0.0), 1.0)
    dx, dy, dz = wx - t * ux, wy - t * uy, wz - t * uz
    return dx * dx + dy * dy + dz * dz


@numba.njit(cache=True)
def _polyline_d2(px, py, pz, pts, k, o0, o1):
    """Squared distance from p to the one or two segments of the polyline ``pts[o0:o1]`` at its
    point k (the point itself for a one-point polyline)."""
    best = (px - pts[k, 0]) ** 2 + (py - pts[k, 1]) ** 2 + (pz - pts[k, 2]) ** 2
    if k > o0:
        best = min(best, _segment_d2(px, py, pz, pts, k - 1, k))
    if k < o1 - 1:
        best = min(best, _segment_d2(px, py, pz, pts, k, k + 1))
    return best


@numba.njit(cache=True, inline="always")
def _find(ids, n, value):
    """Index of ``value`` among ``ids[:n]``, or -1 (a strand meets a few dozen others)."""
    for u in range(n):
        if ids[u] == value:
            return u
    return -1


@numba.njit(cache=True)
def _overlap_strand(a_id, pts, tan, sid, offsets, length, r2, e2, cos_t, n_nearest, grid):
    """Partners of strand ``a_id``: ``(ids (P,), records (P, 7))``, a record holding count,
    first / last covered point, t at those, and the up / down step counts."""
    order, start, keys, col_start, origin, cell, dims = grid
    o0, o1 = offsets[a_id], offsets[a_id + 1]
    la = length[a_id]
    pb = np.empty(16, np.int64)
    pc = np.zeros((16, 7), np.int64)
    n_p = 0
    near_k = np.empty(max(n_nearest, 1), np.int64)
    near_d = np.empty(max(n_nearest, 1), np.float64)
    nb_b = np.empty(64, np.int64)  # this point's candidates: partner, best d2, its position
    nb_d = np.empty(64, np.float64)
    nb_t = np.empty(64, np.int64)
    for r in range(o0, o1):
        px, py, pz = pts[r, 0], pts[r, 1], pts[r, 2]
        n_near = nearest_within(
            px, py, pz, pts, order, keys, start, col_start, origin, cell, dims, r2, near_k, near_d
        )
        m = 0
        for u_near in range(n_near):
            k, d2 = near_k[u_near], near_d[u_near]
            b_id = sid[k]
            if b_id == a_id or length[b_id] <= la:
                continue
            ct = tan[r, 0] * tan[k, 0] + tan[r, 1] * tan[k, 1] + tan[r, 2] * tan[k, 2]
            if abs(ct) <= cos_t:
                continue
            if _polyline_d2(px, py, pz, pts, k, offsets[b_id], offsets[b_id + 1]) > e2:
                continue  # within reach of k, but not within enclosed_mm of b's segments at k
            t = k - offsets[b_id]
            found = _find(nb_b, m, b_id)
            if found < 0:
                if m == nb_b.shape[0]:
                    nb_b = np.concatenate((nb_b, np.empty(m, np.int64)))
                    nb_d = np.concatenate((nb_d, np.empty(m, np.float64)))
                    nb_t = np.concatenate((nb_t, np.empty(m, np.int64)))
                nb_b[m], nb_d[m], nb_t[m] = b_id, d2, t
                m = m + 1
            elif d2 < nb_d[found] or (d2 == nb_d[found] and t < nb_t[found]):
                nb_d[found], nb_t[found] = d2, t
        at = r - o0
        for u in range(m):
            b_id, t = nb_b[u], nb_t[u]
            found = _find(pb, n_p, b_id)
            if found < 0:
                if n_p == pb.shape[0]:
                    pb = np.concatenate((pb, np.empty(n_p, np.int64)))
                    grown = np.zeros((2 * n_p, 7), np.int64)
                    grown[:n_p] = pc
                    pc = grown
                pb[n_p] = b_id
                pc[n_p, 0], pc[n_p, 1], pc[n_p, 2] = 1, at, at
                pc[n_p, 3], pc[n_p, 4], pc[n_p, 5], pc[n_p, 6] = t, t, 0, 0
                n_p = n_p + 1
            else:
                step = t - pc[found, 4]  # t at the last covered point
                if step > 0:
                    pc[found, 5] += 1
                elif step < 0:
                    pc[found, 6] += 1
                pc[found, 0] += 1
                pc[found, 2] = at
                pc[found, 4] = t
    return pb[:n_p].copy(), pc[:n_p].copy()


def _overlap_runs_reference(s: Strands, cfg: StitchConfig):
    """Plain numpy version of :func:`_overlap_runs` (a KD-tree query of the nearest
    ``overlap_neighbours`` within reach, then sorts), for tests."""
    if s.n_strands < 2:
        return None
    pts = s.points.astype(np.float64)
    tan = s.tangents().astype(np.float64)
    sid = np.repeat(np.arange(s.n_strands), s.counts)
    pos = np.arange(s.n_points) - s.offsets[:-1][sid]
    length = s.arc_lengths()
    reach = _overlap_reach(s, cfg)
    k = min(cfg.overlap_neighbours, s.n_points)
    dist, idx = cKDTree(pts).query(pts, k=k, distance_upper_bound=reach)
    rows = np.broadcast_to(np.arange(s.n_points)[:, None], idx.shape)
    ok = np.isfinite(dist)
    rows, idx = rows[ok], idx[ok]
    other = sid[idx]
    ok = (other != sid[rows]) & (length[other] > length[sid[rows]])
    ok &= np.abs(np.sum(tan[rows] * tan[idx], 1)) > np.cos(np.radians(cfg.enclosed_deg))
    rows, idx, other = rows[ok], idx[ok], other[ok]
    # within enclosed_mm of the other strand's one or two segments at that point
    first, last = s.offsets[other], s.offsets[other + 1] - 1
    d = np.linalg.norm(pts[rows] - pts[idx], axis=1)
    for step, has in ((-1, idx > first), (1, idx < last)):
        nb = np.where(has, idx + step, idx)
        d = np.minimum(d, polyline.point_segment_distance(pts[rows], pts[idx], pts[nb]))
    ok = d <= cfg.enclosed_mm
    rows, idx, other = rows[ok], idx[ok], other[ok]
    if not len(rows):
        return None
    # the closest covering point of each (point, longer strand)
    key = rows * s.n_strands + other
    order = np.lexsort((np.linalg.norm(pts[rows] - pts[idx], axis=1), key))
    first = np.ones(len(order), bool)
    first[1:] = key[order][1:] != key[order][:-1]
    sel = order[first]
    rows, other, along = rows[sel], other[sel], pos[idx[sel]]
    pair = sid[rows] * s.n_strands + other
    order = np.lexsort((pos[rows], pair))  # per pair, in the short strand's point order
    pair, along, at = pair[order], along[order], pos[rows][order]
    uniq, start, count = np.unique(pair, return_index=True, return_counts=True)
    end = start + count - 1
    same = pair[1:] == pair[:-1]
    grp = np.searchsorted(uniq, pair[:-1])
    steps = np.diff(along)
    up = np.bincount(grp[same], weights=(steps[same] > 0), minlength=len(uniq))
    down = np.bincount(grp[same], weights=(steps[same] < 0), minlength=len(uniq))
    return {
        "short": uniq // s.n_strands,
        "long": uniq % s.n_strands,
        "count": count,
        "s_first": at[start],
        "s_last": at[end],
        "t_first": along[start],
        "t_last": along[end],
        "monotonic": np.maximum(up, down) >= 0.9 * np.maximum(count - 1, 1),
    }


def enclosed_prune(s: Strands, cfg: StitchConfig, reach: float | None = None) -> tuple[Strands, int]:
    """Drop strands almost entirely contained in a longer strand: ``(kept, number dropped)``.
    ``reach``: the overlap tests' search radius, mm (default: from ``s``, :func:`_overlap_reach`)."""
    runs = _overlap_runs(s, cfg, reach)
    if runs is None:
        return s, 0
    covered = runs["count"] / s.counts[runs["short"]]
    drop = np.zeros(s.n_strands, bool)
    drop[runs["short"][(covered >= cfg.enclosed_fraction) & runs["monotonic"]]] = True
    return s[~drop], int(drop.sum())


def overlap_merge(s: Strands, cfg: StitchConfig, reach: float | None = None) -> tuple[Strands, int]:
    """Fuse strand pairs whose ends trace the same hair: the shorter strand's end runs along
    the longer strand's end; the union keeps the longer strand and the short one's remainder.
    Each strand merges at most once per call. Returns ``(strands, number of merges)``.
    ``reach``: as for :func:`enclosed_prune`."""
    runs = _overlap_runs(s, cfg, reach)
    if runs is None:
        return s, 0
    a, b, cnt = runs["short"], runs["long"], runs["count"]
    na, nb = s.counts[a], s.counts[b]
    s0, s1 = runs["s_first"], runs["s_last"]
    t0, t1 = runs["t_first"], runs["t_last"]
    contiguous = cnt >= 0.8 * (s1 - s0 + 1)
    at_a_end = (s0 <= 1) | (s1 >= na - 2)
    at_b_end = (np.minimum(t0, t1) <= 1) | (np.maximum(t0, t1) >= nb - 2)
    partial = (cnt / na < cfg.enclosed_fraction) & (cnt >= cfg.min_overlap_points)
    cand = np.flatnonzero(runs["monotonic"] & contiguous & at_a_end & at_b_end & partial)
    if not cand.size:
        return s, 0
    used = np.zeros(s.n_strands, bool)
    merged = []
    for k in cand[np.argsort(-cnt[cand], kind="stable")].tolist():
        ia, ib = int(a[k]), int(b[k])
        if used[ia] or used[ib]:
            continue
        pa, pb = s.strand(ia), s.strand(ib)
        # orient b so the overlap is at its tail, a so the overlap is at its head
        b_rev = min(t0[k], t1[k]) <= 1 and max(t0[k], t1[k]) < nb[k] - 2
        a_rev = s0[k] > 1
        if b_rev:
            pb = pb[::-1]
        if a_rev:
            pa = pa[::-1]
        lo, hi = (s0[k], s1[k]) if not a_rev else (na[k] - 1 - s1[k], na[k] - 1 - s0[k])
        # along b (after orientation) the run must advance as a advances: one hair, not a fold
        tb0 = (nb[k] - 1 - t0[k]) if b_rev else t0[k]
        tb1 = (nb[k] - 1 - t1[k]) if b_rev else t1[k]
        if (tb1 - tb0) * (-1 if a_rev else 1) <= 0 or lo > 1:
            continue
        merged.append(np.concatenate([pb, pa[hi + 1 :]]))
        used[ia] = used[ib] = True
    if not merged:
        return s, 0
    return Strands.concatenate([s[~used], Strands.from_list(merged)]), len(merged)


def junction_candidates(
    pos: np.ndarray,  # [E, 3] end positions
    points: np.ndarray,  # [P, 3] candidate junction points
    junction_mm: float,
) -> tuple[np.ndarray, np.ndarray]:
    """All (end, point) pairs within ``junction_mm``, sorted by (end, point): one batched
    KD-tree query over the points."""
    if not len(pos) or not len(points):
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    return ball_pairs(cKDTree(points), pos, junction_mm, return_sorted=True)


def junction_candidates_reference(pos, points, junction_mm) -> tuple[np.ndarray, np.ndarray]:
    """The plain all-pairs version :func:`junction_candidates` is tested against."""
    d = np.linalg.norm(pos[:, None, :] - points[None, :, :], axis=2)
    e, j = np.nonzero(d <= junction_mm)
    return e.astype(np.int64), j.astype(np.int64)


#: ball spacing along an end's line, in lateral reaches, for :func:`junction_candidates_ahead`
#: (fewer, larger balls: fewer queries, more points each to test)
AHEAD_STEP = 2.0


def junction_candidates_ahead(
    pos: np.ndarray,  # [E, 3] end positions
    out: np.ndarray,  # [E, 3] unit outward tangents at the ends
    points: np.ndarray,  # [P, 3] candidate junction points
    junction_mm: float,
    ahead_mm: float,
    lateral_mm: float,
) -> tuple[np.ndarray, np.ndarray]:
    """All (end, point) pairs within ``junction_mm`` of the end, or ahead of it (along its
    outward tangent) within ``ahead_mm`` of it and ``lateral_mm`` of that line, sorted by (end,
    point). The capped cylinder ahead is covered by balls of radius ``hypot(lateral, h / 2)``
    every ``h <= AHEAD_STEP * lateral_mm`` along the line, so each query stays small where one
    ball of ``ahead_mm`` would hold thousands of a dense brow's points. Without a reach beyond
    the ball (``ahead_mm <= junction_mm`` or ``lateral_mm <= 0``): :func:`junction_candidates`."""
    if not (ahead_mm > junction_mm and lateral_mm > 0) or not len(pos) or not len(points):
        return junction_candidates(pos, points, junction_mm)
    tree = cKDTree(points)
    e, j = ball_pairs(tree, pos, junction_mm)
    k = int(np.ceil(ahead_mm / (AHEAD_STEP * lateral_mm))) + 1
    t = np.linspace(0.0, ahead_mm, k)
    centres = (pos[:, None, :] + t[None, :, None] * out[:, None, :]).reshape(-1, 3)
    rows, hit = ball_pairs(tree, centres, float(np.hypot(lateral_mm, 0.5 * (t[1] - t[0]))))
    end = rows // k
    gap = points[hit] - pos[end]
    dist2 = np.sum(gap * gap, 1)
    along = np.sum(gap * out[end], 1)
    ok = (along >= 0) & (dist2 <= ahead_mm**2) & (dist2 - along * along <= lateral_mm**2)
    e, j = np.concatenate([e, end[ok]]), np.concatenate([j, hit[ok]])
    key = np.unique(e * len(points) + j)
    return key // len(points), key % len(points)


def junction_candidates_ahead_reference(pos, out, points, junction_mm, ahead_mm, lateral_mm):
    """The plain all-pairs version :func:`junction_candidates_ahead` is tested against."""
    gap = points[None, :, :] - pos[:, None, :]
    dist2 = np.sum(gap * gap, 2)
    along = np.einsum("epk,ek->ep", gap, out)
    ahead = (along >= 0) & (dist2 <= ahead_mm**2) & (dist2 - along * along <= lateral_mm**2)
    e, j = np.nonzero((dist2 <= junction_mm**2) | ahead)
    return e.astype(np.int64), j.astype(np.int64)


def junction_cleanup(s: Strands, cfg: StitchConfig) -> tuple[Strands, int]:
    """One round of junction clean-up (see :class:`StitchConfig` ``junction_*``): ``(strands,
    number of junctions re-paired)``. Each strand takes part in at most one re-pairing per
    round, the largest gains first (A's turn at j minus B's turn into the taken piece)."""
    if cfg.junction_mm <= 0 or s.n_strands < 2:
        return s, 0
    geo = _junction_geometry(s, cfg.junction_window_mm)
    if geo is None:
        return s, 0
    pts, o, sid, arc, length, spacing, m, local = geo
    interior = (arc >= cfg.junction_margin_mm) & (length[sid] - arc >= cfg.junction_margin_mm)
    interior &= (local >= m) & (s.counts[sid] - 1 - local >= m)
    cand = np.flatnonzero(interior)
    if not len(cand):
        return s, 0
    pos, out = strand_ends(s, cfg.junction_window_mm)
    # beyond the ball, only points ahead of the end near its line
    e, j = junction_candidates_ahead(
        pos, out, pts[cand], cfg.junction_mm, cfg.junction_ahead_mm, cfg.junction_ahead_lateral_mm
    )
    j = cand[j]
    keep = (sid[j] != e // 2) & np.repeat(length >= cfg.junction_window_mm, 2)[e]
    e, j = e[keep], j[keep]
    if not len(e):
        return s, 0
    ahead_pt = polyline.unit(pts[j + m] - pts[j])
    behind_pt = polyline.unit(pts[j - m] - pts[j])
    ob = out[e]
    forward = np.sum(ob * ahead_pt, 1) >= np.sum(ob * behind_pt, 1)
    taken = np.where(forward[:, None], ahead_pt, behind_pt)  # the piece of A that B would take
    left = np.where(forward[:, None], behind_pt, ahead_pt)  # the piece A keeps
    a_turn = _turn_deg(-left, taken)
    b_turn = _turn_deg(ob, taken)
    in_front = np.sum((pts[j] - pos[e]) * ob, 1) >= -cfg.junction_mm  # j is not behind B's end
    gain = a_turn - b_turn
    good = (b_turn <= cfg.junction_angle_deg) & (gain >= cfg.junction_gain_deg) & in_front
    e, j, forward, gain = e[good], j[good], forward[good], gain[good]
    if not len(e):
        return s, 0
    return _take_pieces(s, sid, e, j, forward, gain, spacing, keep_rest=True)


def _junction_geometry(s: Strands, window_mm: float):
    """Per point of ``s``: ``(points (P, 3) float64, offsets, strand (P,), arc length (P,),
    strand lengths (S,), spacing (the median segment), window in points, index in its
    strand (P,))``; None without a segment of positive length."""
    pts = s.points.astype(np.float64)
    o = s.offsets
    sid = polyline.strand_index(o)
    arc = polyline.cumulative_arc_length(s.points, o)
    seg = polyline.segment_lengths(s.points, o)
    seg = seg[seg > 0]
    if not len(seg):
        return None
    spacing = float(np.median(seg))
    m = max(1, int(round(window_mm / spacing)))
    return pts, o, sid, arc, arc[o[1:] - 1], spacing, m, np.arange(len(pts)) - o[:-1][sid]


def _turn_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle between unit vectors ``a`` and ``b`` (both ``(K, 3)``), degrees."""
    return np.degrees(np.arccos(np.clip(np.sum(a * b, 1), -1.0, 1.0)))


def _take_pieces(
    s: Strands, sid, e, j, forward, gain, spacing: float, keep_rest: bool
) -> tuple[Strands, int]:
    """Strand B (the strand of end ``e``) takes strand A's piece from point ``j`` on, towards
    A's tail where ``forward``, else its head; ``keep_rest``: A keeps its other piece, else it
    is dropped. ``sid``: each point's strand. Each strand takes part once, the largest
    ``gain`` first (fixed tie order)."""
    o = s.offsets
    busy = np.zeros(s.n_strands, bool)
    joined, kept = [], []
    for k in np.lexsort((j, e, -gain)).tolist():
        b, a = int(e[k] // 2), int(sid[j[k]])
        if busy[a] or busy[b]:
            continue
        busy[a] = busy[b] = True
        pb = s.strand(b) if e[k] % 2 == 1 else s.strand(b)[::-1]  # B ends where it meets A
        pa = s.strand(a)
        i = int(j[k] - o[a])
        piece = pa[i:] if forward[k] else pa[: i + 1][::-1]
        joined.append(np.concatenate(_fill_gaps([pb, piece], spacing)))
        if keep_rest:
            kept.append(pa[: i + 1] if forward[k] else pa[i:])
    return Strands.concatenate([s[~busy], Strands.from_list(joined + kept)]), len(joined)


def hook_join(s: Strands, cfg: StitchConfig) -> tuple[Strands, int]:
    """One round of hook joins (see :class:`StitchConfig` ``hook_mm``): ``(strands, number of
    joins)``. Each strand takes part in at most one join per round, the largest gains first
    (B's turn into the hook minus its turn into the long piece)."""
    if cfg.hook_mm <= 0 or cfg.junction_mm <= 0 or s.n_strands < 2:
        return s, 0
    geo = _junction_geometry(s, cfg.junction_window_mm)
    if geo is None:
        return s, 0
    pts, o, sid, arc, length, spacing, m, local = geo
    last = s.counts[sid] - 1 - local  # points after this one on its strand
    from_tail = length[sid] - arc
    # j is past A's end point (a hook of one segment at least), within hook_mm of it, and A's
    # long piece beyond j is at least the direction window long
    near_head = (local >= 1) & (arc <= cfg.hook_mm) & (last >= m) & (from_tail >= cfg.junction_window_mm)
    near_tail = (last >= 1) & (from_tail <= cfg.hook_mm) & (local >= m) & (arc >= cfg.junction_window_mm)
    near_head &= ~near_tail  # a strand shorter than both reaches has no long piece
    cand = np.flatnonzero(near_head | near_tail)
    if not len(cand):
        return s, 0
    pos, out = strand_ends(s, cfg.tangent_mm)
    ball = cfg.hook_ball_mm or cfg.junction_mm
    e, j = junction_candidates(pos, pts[cand], ball)
    j = cand[j]
    keep = sid[j] != e // 2
    if cfg.hook_stub_mm > 0:
        keep &= length[e // 2] <= cfg.hook_stub_mm
    e, j = e[keep], j[keep]
    if not len(e):
        return s, 0
    head = near_head[j]
    long_end = np.where(head, j + m, j - m)
    hook_end = np.where(head, o[:-1][sid[j]], o[1:][sid[j]] - 1)
    taken = polyline.unit(pts[long_end] - pts[j])  # into A's long piece
    hook = polyline.unit(pts[hook_end] - pts[j])  # along the hook to A's end
    ob = out[e]
    b_turn = _turn_deg(ob, taken)
    hook_turn = _turn_deg(ob, hook)
    in_front = np.sum((pts[j] - pos[e]) * ob, 1) >= -ball  # j is not behind B's end
    gain = hook_turn - b_turn
    good = (b_turn <= cfg.hook_angle_deg) & (gain >= cfg.junction_gain_deg) & in_front
    if not good.any():
        return s, 0
    return _take_pieces(s, sid, e[good], j[good], head[good], gain[good], spacing, keep_rest=False)


#: crossing-swap passes after the rounds (a strand takes part in one swap per pass)
SWAP_PASSES = 3


def swap_candidates(
    points: np.ndarray,  # [P, 3] candidate contact points (interior points of all strands)
    strand_id: np.ndarray,  # [P] strand of each point
    reach_mm: float,
    rows: np.ndarray | None = None,  # [Q] only pairs with at least one of these points
) -> tuple[np.ndarray, np.ndarray]:
    """All pairs (a, b), a < b, of points of different strands within ``reach_mm``, sorted:
    one KD-tree pass (batched over ``rows`` where given)."""
    if len(points) < 2:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    tree = cKDTree(points)
    if rows is None:
        pairs = tree.query_pairs(reach_mm, output_type="ndarray").astype(np.int64)
    else:
        q, other = ball_pairs(tree, points[rows], reach_mm)
        pairs = np.stack([np.asarray(rows, np.int64)[q], other], 1)
    pairs = pairs[strand_id[pairs[:, 0]] != strand_id[pairs[:, 1]]]
    pairs.sort(axis=1)
    pairs = np.unique(pairs, axis=0) if rows is not None else pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]
    return pairs[:, 0], pairs[:, 1]


def swap_candidates_reference(points, strand_id, reach_mm) -> tuple[np.ndarray, np.ndarray]:
    """The plain all-pairs version :func:`swap_candidates` is tested against."""
    d = np.linalg.norm(points[:, None, :] - points[None, :, :], axis=2)
    a, b = np.nonzero((d <= reach_mm) & (strand_id[:, None] != strand_id[None, :]))
    keep = a < b
    return a[keep].astype(np.int64), b[keep].astype(np.int64)


def _mispredict(near_in, far_in, contact, near_out, far_out) -> np.ndarray:
    """Degrees by which a piece arriving at ``contact`` (its points ``far_in`` -> ``near_in``
    -> contact, one chord apart) mispredicts the piece leaving it (contact -> ``near_out`` ->
    ``far_out``), and back: each side's last chord turned by its own last turn, against the
    other side's first chord. Straight and evenly curved continuations score ~0."""
    c1, c0 = polyline.unit(contact - near_in), polyline.unit(near_in - far_in)
    o1, o2 = polyline.unit(near_out - contact), polyline.unit(far_out - near_out)
    fwd = polyline.unit(c1 + (c1 - c0))
    back = polyline.unit(o1 - (o2 - o1))
    ang = lambda u, v: np.degrees(np.arccos(np.clip(np.sum(u * v, -1), -1.0, 1.0)))  # noqa: E731
    return 0.5 * (ang(fwd, o1) + ang(back, c1))


def crossing_swap(
    s: Strands, cfg: StitchConfig, only: np.ndarray | None = None
) -> tuple[Strands, int, np.ndarray]:
    """One pass of the crossing swap (see :class:`StitchConfig` ``swap_*``): ``(strands,
    number of swaps, mask [S'] of the strands it made)``. Each strand takes part in at most one
    swap per pass, the largest gains first; ends are unchanged, so the set of strand ends and
    their count are kept. ``only`` (mask [S]): look only at contacts of these strands (the
    next pass needs just those of the strands the last one made)."""
    none = np.zeros(s.n_strands, bool)
    if cfg.swap_mm <= 0 or s.n_strands < 2:
        return s, 0, none
    n = s.n_strands
    pts = s.points.astype(np.float64)
    o = s.offsets
    sid = polyline.strand_index(o)
    seg = polyline.segment_lengths(s.points, o)
    seg = seg[seg > 0]
    if not len(seg):
        return s, 0, none
    spacing = float(np.median(seg))
    h = max(1, int(round(0.5 * cfg.swap_window_mm / spacing)))
    local = np.arange(len(pts)) - o[:-1][sid]
    interior = (local >= 2 * h) & (s.counts[sid] - 1 - local >= 2 * h)
    cand = np.flatnonzero(interior)
    if len(cand) < 2:
        return s, 0, none
    rows = None if only is None else np.flatnonzero(only[sid[cand]])
    if rows is not None and not len(rows):
        return s, 0, none
    # points of two touching polylines lie within half a spacing along them of each other
    a, b = swap_candidates(pts[cand], sid[cand], np.hypot(cfg.swap_mm, 0.5 * spacing), rows)
    a, b = cand[a], cand[b]
    if not len(a):
        return s, 0, none
    ta = polyline.unit(pts[a + 1] - pts[a - 1])
    tb = polyline.unit(pts[b + 1] - pts[b - 1])
    off = pts[b] - pts[a]
    lateral = np.linalg.norm(np.cross(off, ta), axis=1)
    ok = lateral <= cfg.swap_mm
    a, b, ta, tb, off = a[ok], b[ok], ta[ok], tb[ok], off[ok]
    if not len(a):
        return s, 0, none
    # one contact per strand pair: its closest point pair
    dist = np.linalg.norm(off, axis=1)
    order = np.lexsort((dist, sid[b], sid[a]))
    a, b, ta, tb = a[order], b[order], ta[order], tb[order]
    first = np.ones(len(a), bool)
    first[1:] = (sid[a][1:] != sid[a][:-1]) | (sid[b][1:] != sid[b][:-1])
    a, b, ta, tb = a[first], b[first], ta[first], tb[first]
    sign = np.where(np.sum(ta * tb, 1) >= 0, 1, -1)  # walk B the way A runs
    contact = 0.5 * (pts[a] + pts[b])
    a_in, a_in2, a_out, a_out2 = pts[a - h], pts[a - 2 * h], pts[a + h], pts[a + 2 * h]
    b_in, b_in2 = pts[b - sign * h], pts[b - 2 * sign * h]
    b_out, b_out2 = pts[b + sign * h], pts[b + 2 * sign * h]
    keep = _mispredict(a_in, a_in2, contact, a_out, a_out2) + _mispredict(b_in, b_in2, contact, b_out, b_out2)
    cross_ab = _mispredict(a_in, a_in2, contact, b_out, b_out2)
    cross_ba = _mispredict(b_in, b_in2, contact, a_out, a_out2)
    gain = keep - (cross_ab + cross_ba)
    good = (gain >= cfg.swap_gain_deg) & (np.maximum(cross_ab, cross_ba) <= cfg.swap_angle_deg)
    a, b, sign, gain = a[good], b[good], sign[good], gain[good]
    if not len(a):
        return s, 0, none
    busy = np.zeros(n, bool)
    new = []
    for k in np.lexsort((b, a, -gain)).tolist():
        sa, sb = int(sid[a[k]]), int(sid[b[k]])
        if busy[sa] or busy[sb]:
            continue
        busy[sa] = busy[sb] = True
        pa, pb = s.strand(sa), s.strand(sb)
        i, j = int(a[k] - o[sa]), int(b[k] - o[sb])
        if sign[k] > 0:
            b_before, b_after = pb[: j + 1], pb[j + 1 :]
        else:  # B runs against A: its piece before the contact (in A's direction) is its tail
            b_before, b_after = pb[j:][::-1], pb[:j][::-1]
        new.append(np.concatenate(_fill_gaps([pa[: i + 1], b_after], spacing)))
        new.append(np.concatenate(_fill_gaps([b_before, pa[i + 1 :]], spacing)))
    made = np.r_[np.zeros(int((~busy).sum()), bool), np.ones(len(new), bool)]
    return Strands.concatenate([s[~busy], Strands.from_list(new)]), len(new) // 2, made


def drop_isolated(s: Strands, cfg: StitchConfig) -> tuple[Strands, int]:
    """Drop strands shorter than ``cfg.isolated_length_mm`` with no point of another strand
    within ``cfg.isolated_mm``: ``(strands, number dropped)``."""
    if cfg.isolated_length_mm <= 0 or s.n_strands < 2:
        return s, 0
    short = np.flatnonzero(s.arc_lengths() < cfg.isolated_length_mm)
    if not len(short):
        return s, 0
    sid = polyline.strand_index(s.offsets)
    is_short = np.zeros(s.n_strands, bool)
    is_short[short] = True
    rows = np.flatnonzero(is_short[sid])
    q, other = ball_pairs(cKDTree(s.points), s.points[rows], cfg.isolated_mm)
    own = sid[rows][q]
    near = np.zeros(s.n_strands, bool)
    near[own[sid[other] != own]] = True
    drop = np.zeros(s.n_strands, bool)
    drop[short] = ~near[short]
    return (s[~drop], int(drop.sum())) if drop.any() else (s, 0)


def stitch(s: Strands, cfg: StitchConfig | None = None, on_round=None) -> Strands:
    """OverlapMerge(TipLink(JunctionCleanup(EnclosedPrune(strands)))), repeated until nothing
    changes or ``cfg.rounds`` rounds have run (paper: 30); then up to :data:`SWAP_PASSES`
    crossing-swap passes and :func:`drop_isolated`. ``on_round(text)``, when given, hears what
    each round did (for progress displays)."""
    cfg = cfg or StitchConfig()
    # One search reach for the whole run, from the traced strands, whose segments the tracing
    # step sets; taken afresh at each call it grew with the longest link or join the rounds had
    # made anywhere (0.40 -> 0.53 mm over four rounds on a 1M-Gaussian beard), and so did the
    # cost of every later call (see ``enclosed_mm``).
    reach = _overlap_reach(s, cfg)
    for k in range(cfg.rounds):
        s, pruned = enclosed_prune(s, cfg, reach)
        s, _ = junction_cleanup(s, cfg)
        s, hooks = hook_join(s, cfg)
        s, links = tip_link_round(s, cfg)
        s, merges = overlap_merge(s, cfg, reach)
        if on_round is not None:
            on_round(f"round {k + 1}: {links} links, {merges} merged, {pruned} pruned, {s.n_strands} strands")
        # re-paired junctions do not extend the rounds: on the dense beard counting them added
        # a fourth round (+20% time) that changed F1 / SC by nothing; hook joins, like links,
        # leave new ends that the next round may join
        if pruned + hooks + links + merges <= cfg.min_change_fraction * max(s.n_strands, 1):
            break
    made = None
    for _ in range(SWAP_PASSES):
        s, swaps, made = crossing_swap(s, cfg, made)
        if not swaps:
            break
    s, _ = drop_isolated(s, cfg)
    return s
