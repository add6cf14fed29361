"""Joint team localization over dead-reckoned track hypotheses (an online engine for ``clips locate``).

The paper's engine (Sections IV-B, IV-C; :mod:`clips_fusion.team`) keeps, per member, a set of
candidate *cells* and couples members only through their current beliefs.  That loses the
correlation between team mates: "if a is in the west wing then b, who heard a at −70 dBm for a
minute, is in the west wing too" is forgotten after each round.  This engine keeps it, at the price
of a richer state: each member ``a`` carries hypotheses ``h`` about *where its walk started* and
*how its dead reckoning is rotated*,

    x_h(t) = s_h + κ_h R(δ_h) (P_a(t) − P_a(t_h)),        h = (s_h, δ_h, κ_h, t_h)

with ``P_a`` the member's dead-reckoned path (sum of its displacement events, from (0, 0)),
``s_h`` the position at the hypothesis' anchor time ``t_h`` (the start; a known entry point; the
end of a stop after which the phone may sit differently), ``δ_h`` a heading offset on a grid
(``heading_offsets_deg``, the phones' compass error, cf. the paper's Fig. 11) and ``R(δ)`` the
clockwise rotation; ``κ_h`` is a stride scale (1 at the start; see ``branch_scales``).  The evidence, in the log domain:

* unary (walls, Section IV-C's elimination made soft): ``log ε_w`` for every displacement event
  whose segment ``x_h(t_{k-1}) → x_h(t_k)`` crosses a cell that is not accessible, plus the prior
  ``−δ²/(2σ_δ²)``;
* pairwise (the beacons, Section IV-B's RSS model): for every round and each direction ``j ← i``
  of the pair, a beacon heard at path loss ``m`` gives ``log(ε + (1−ε) N(m; L(x_i, x_j), σ²)/N(0; 0, σ²))``
  and a beacon not heard (``j`` heard somebody, ``i`` was heard by someone) gives
  ``log(ε + (1−ε) Φ((L − m_max)/σ))`` with ``m_max = tx_power − sensitivity`` (the censored
  likelihood of :mod:`clips_fusion.team`); ``L`` is the RSS map at the cells holding both points.
  These are summed over the *whole* history into a matrix ``M_ab[h_a, h_b]`` per pair.

The team posterior is ``p({h}) ∝ Π_a exp(u_a(h_a)) Π_{a<b} exp(M_ab(h_a, h_b))``; its member
marginals come from loopy belief propagation (sum-product in the log domain, damped, warm-started)
over the team graph.  A member's position belief is the push-forward of its marginal through
``x_h(t)``; its reported candidates, centre and credible radius are those of that belief on the
grid, and it converges when ``converge_mass`` (80 %) of the belief lies within ``converge_radius_m``
of the centre for ``converge_hold`` events in a row (the job's rule, :mod:`clips_fusion.locate`, with
its own mass) and no rigid shift of the team fits as well (below).

It is online (every state uses only the events so far).  Hypotheses are pruned when their belief
falls ``prune_nats`` below the best; a member enters the pair factors only once it holds at most
``max_hypotheses`` (until then its walls narrow it alone, and the rounds are kept and replayed for
it when it enters: nothing is lost, only delayed).  ``benchmarks/diag_joint_start.py`` is the
offline, whole-mission version of the same model.

Tracks are piecewise rigid: every ``branch_every_m`` walked a paired member's hypotheses are
re-anchored where they stand, with children over small changes of δ (and κ) and, by default, one
cell east, west, north and south (``branch_jitter_m``): the track's own errors are then corrected
rather than carried; a member left with few hypotheses is re-anchored after every cell walked until they fill
the cap again (``branch_when_few``).  On a large floor the walls alone take long to bring a member down to
``max_hypotheses`` (ILC site2/F4: 2,551 cells x 5 offsets, paired after about 45 m walked);
``start_spacing_m`` thins the starts to one per block, which pairs members after about 20 m there
but, on plans of narrow rooms and symmetric wings, lets a mirrored start that happens to sit on the
lattice beat the true one (benchmarks/bench_locate_synth.py), so it is an option, not the default.
By default (``coarse_pairs``) a member instead enters the pair factors at once, through units of one
start block and one δ scored on a representative track, is pruned on that belief, and moves to its
own hypotheses once it holds ``max_hypotheses`` (every round replayed then).

Confident wrong fixes.  On a floor that repeats itself (benchmarks/bench_locate_synth.py's
``hospital``: equal rooms every 10 m along a 260 m corridor) the whole team can be moved by a period
and still fit the walls and the beacons: there the team's joint score of the true placement and of
the engine's (wrong) one differ by about 2 nats after 30-45 m, while plain loopy BP puts the truth
15-57 nats below, and the cap then drops it.  So, by default (``shift_check``), a member converges
only if no rigid shift of the whole team fits as well (:mod:`clips_fusion.ambiguity`, scored with
this engine's own walls and beacons on each member's most probable track): on the synthetic floors
that withheld 19 of 21 wrong fixes (seeds 1 and 2) and kept 102 of 103 right ones, most of them
later; on ILC it changed one of 72 member runs.

Overconfident BP, and the truth lost early.  Loopy BP on a dense team graph counts the same
evidence many times around its loops.  On ILC site2/F4 (benchmarks/bench_locate_ilc.py, exact dead
reckoning, round-robin team 1) the true hypothesis of a member was 8-10 nats below the best after
10 m walked (3-4 beacon rounds) and was pruned by 20 m for five of six members; then the others'
messages pulled the sixth away from its truth (92 nats below at 40 m).  Since the sixth session the
messages are fractional (``bp_edge_weight`` ρ = 0.6, tree-reweighted BP with a constant edge
weight; :func:`team_bp`): the same team kept the truth for every member and converged on it.  Over
seeds 1 and 2 and both ILC team sets (48 member runs per dead reckoning) ρ = 0.6 met both goals of
the issue for 27 member runs with exact dead reckoning (12 with plain BP) and 10 with the phones (9),
with 1 and 8 wrong fixes (6 and 13).  On the synthetic floors of benchmarks/bench_locate_synth.py
(teams of four) it converges more members (118 of 144 against 105) but later: 45 within 50 m and
within 3 m against 49, with 4 wrong fixes against 2 (the README has the tables).
``cap_block_m`` (the cap keeps a foothold per block) is an option, measured and not the default.
Large teams: a member of a team of 16 counts 15 messages, 9 at ρ = 0.6, and on building48 such
teams converged together on wrong placements; capping ρ at 3 / d (``bp_max_weighted_degree``) fixed
those and broke a team of 16 on building100, so it is an option, and ``clips locate --engine auto``
runs the paper's engine for teams beyond ``AUTO_JOINT_MAX_MEMBERS`` (8 then, 12 since coarse to fine, below).

Coarse to fine (``coarse_refine``).  A member on units is scored against its team mates on one
representative track per unit, from the block's central cell; on a large floor the blocks are
3 x 3 cells and more (building100, 5,655 cells: 4 x 4, 8 m), so each team mate's beacons are
scored as if the member walked up to ~6 m from where a hypothesis in that block walks.  The
member's coarse belief takes that error once per team mate.  On a building100 team of 12
(benchmarks/diag_joint_convergence.py --demo building100:12, which prints the distance from the
truth to the nearest hypothesis) the truth's units fell 10-12 nats below the best while the walls
alone put them 1-5 nats below, and were pruned at 15-25 m walked for 10 of 12 members; the team
then converged on a placement 40-160 m off.  Re-forming the units on finer blocks as the walls
prune (one representative per 2 x 2 or 3 x 3 block) kept the truth: in the same team all 12
members converged, none on a wrong fix (final errors 0.3-2.7 m).  It is on from seven members
(teams of 8 and 12 on building100: both goals for 10 of 16 members against 2, and 8 of 24
against 1); for teams of 4-6 the effect is within noise (ILC site2/F4 with the phones: 33 of 96
member runs meet both goals against 38; the six synthetic floors: 31 of 72 against 27), so they
keep the coarse units.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Mapping

import numpy as np
from scipy.special import ndtr

from pdr.displacement import Displacement

from .bp import team_bp
from .floorplan import FloorPlan
from .radio import Unheard
from .rssmap import physical_memory_bytes
from .team import MemberState, jumped_from_fix

LOSS_STEP_DB = 0.05  # quantisation of the stored path loss (σ is several dB)
MAX_LEAD_CELLS = 4  # walked_since: more than this since the last event is an error (frames that do not match)
LQ_MAX_BYTES = 1 << 30  # JointTeamLocalizer._quantise_pathloss: at most 1 GiB of uint16 (23,170 cells)
COARSE_REFINE_MIN_MEMBERS = 7  # JointParams.coarse_refine None: coarse-to-fine units from this team size
LOGLIK_BLOCK_BYTES = 1 << 20  # JointTeamLocalizer._loglik: rows of the quantised path loss gathered per block, ~1 MB
BP_PAIR_MIN_BYTES = 1 << 29  # JointTeamLocalizer._bp: pair matrices + the exponentiated copies BP keeps, 512 MiB at least

__all__ = ["BP_PAIR_MIN_BYTES", "COARSE_REFINE_MIN_MEMBERS", "JointParams", "JointTeamLocalizer", "SmoothedTrack", "ancestral_mean", "ancestral_mean_reference", "diverse_top",
           "team_bp", "segment_hits_wall", "segment_hits_wall_reference", "start_blocks", "start_cells",
           "duplicate_groups", "merge_duplicates", "merge_duplicates_reference"]


@dataclass(frozen=True)
class JointParams:
    """Parameters of :class:`JointTeamLocalizer` (units in the names).

    heading_offsets_deg : grid of δ, the dead reckoning's heading offset (clockwise +).
    coarse_pairs : a member with more than ``max_hypotheses`` hypotheses at its start enters the
        pair factors at once through *units* (start block x δ, the finest blocks that give at most
        ``max_hypotheses`` units): the beacons are scored on each unit's representative track (the
        block's central start), the walls on every hypothesis, and a unit's unary is the
        log-sum-exp of its hypotheses'; it moves to its own hypotheses once the walls bring it to
        ``max_hypotheses`` (the rounds are replayed then).
    coarse_prune_on_belief : while on units, a member is pruned on its belief (walls and the
        units' beacons), so it reaches its own hypotheses sooner.  Without it, the units' blurred
        evidence alone pulled the four-member team of tests/test_joint.py into a mirrored mode
        13-36 m off; with it that team converges within 2 m, after 22-38 m instead of 36-52 m.
    coarse_refine : coarse to fine: whenever the pruning leaves a member on units so few
        hypotheses that finer start blocks give at most ``max_hypotheses`` units, its units are
        formed again on the finest such blocks, each represented by its hypothesis that starts
        nearest the block's central cell, and its pair matrices are rebuilt (every round replayed).
        None (the default): on for a team of at least :data:`COARSE_REFINE_MIN_MEMBERS` (7)
        members.  Why (fourteenth session, module notes): the first units are blocks of 3 x 3
        cells and more (4 x 4 on building100: 8 m), and a track from a block's centre scores a
        team mate's beacons as if the member walked up to ~6 m off; a member's coarse belief takes
        that error once per team mate, so the truth fell below the cut while still on units, at
        15-25 m walked, for 10 of 12 members of a building100 team (every one then fixed 40-160 m
        off).  With it, teams of 8 and 12 on building100 met both goals for 10 of 16 members
        against 2 and 8 of 24 against 1; on teams of 4-6 it is within noise (ILC, phones, 96 runs:
        33 against 38; the synthetic floors, 72 runs: 31 against 27).
    coarse_prune_nats : an option (None, the default: ``prune_nats``): a member on units keeps the
        hypotheses within this many nats of its best.  The units' beacons are scored on a
        representative's track, blurred evidence that put the truth 10-11 nats down on
        building100's second team of 12 while it still held 8,000-10,000 hypotheses on 4 x 4
        blocks, before finer units fitted.  Measured in the fourteenth session with 20 and
        coarse to fine (benchmarks/bench_large_teams.py, seeds 1-2; both goals / wrong fixes):
        building100's teams of 12 12 / 4 of 24 against 8 / 10, but its teams of 8 6 / 1 of 16
        against 10 / 0 and building48's 9 / 0 against 11 / 0 (teams of 12 there 13 / 0 against
        14 / 0): fewer wrong fixes, fewer goals, so not the default.
    coarse_bound : an option (False, the default): a unit's beacons are scored at the best placement its
        block allows (an upper bound of its hypotheses'): each beacon's path loss is not the one between the
        representatives' cells but the interval of path losses between the cells within ``k − 1`` cells
        (k the block's side) of them, and a path loss inside the interval costs nothing
        (:meth:`JointTeamLocalizer._loglik`, ``radii``).  Why (nineteenth session,
        benchmarks/bench_team_entry.py): a team that enters together hears itself at 40-70 dB, where the
        path loss changes by ~9 dB per 2 m (39.6 dB in one cell, 48.6 at 2 m, 57.7 at 4 m); the
        representatives of the true units stand up to 4 m from the members' true starts, so the true
        placement's beacons are scored as if members 4 m apart stood in one cell: on a building48 team of
        five, -131 nats over the first 15 s at the truth's representatives against -53 at the true cells,
        and the truth's units fell 9-12 nats below the best (the walls alone: 0.5-5) and were pruned at
        6-12 m walked.  With it the truth is kept on units to 20-25 m, but lost after (the fine pair
        factors, below): on nine teams of five entering together (building48, corridors48, lwing, seeds
        1-3, 45 member runs, the shift check as before) with ``together_radius_m`` it made 18 wrong fixes
        against 25 and met both goals for 2 against 3; not the default.  Without the quantised path-loss
        matrix (floors beyond :data:`LQ_MAX_BYTES`) it is off.
    start_spacing_m : None: a walk may start on every accessible cell; else one start per block of
        about this side (:func:`start_cells`), fewer hypotheses on a large floor so members enter the
        pair factors sooner (the start is then only known to the block until ``branch_jitter_m``
        moves it; not the default: see the module notes).
    heading_prior_deg : σ_δ of the N(0, σ_δ²) prior on δ.
    regrid_gap_s : a member standing still (no displacement event) this long may have turned its
        phone: its hypotheses are re-anchored where they stand, each with the whole δ grid again.
    branch_every_m, branch_offsets_deg, branch_sigma_deg : every this many metres walked (once the
        member is in the pair factors) each hypothesis is re-anchored where it stands with children
        δ + Δ, Δ in the offsets, prior N(0, σ²) on Δ (None: rigid tracks).
    branch_jitter_m : at each such re-anchoring, four more children keep the parent's δ and κ and
        stand ±j east and ±j north of it (prior −½ nat; a child in a wall is dropped): process noise
        on the position, so a track's accumulated stride and turn errors can be corrected by the
        walls and beacons (None: one cell; 0: off).
    branch_when_few : with ``branch_every_m`` set, also re-anchor (as every ``branch_every_m``) a
        paired member that holds so few hypotheses that all their children fit under
        ``max_hypotheses``, once it has walked a cell since its last re-anchoring: the rejuvenation
        of a particle filter whose particles collapsed.
        On ILC a member leaving its coarse units (about 25-30 m walked) kept as few as 29-110
        hypotheses, and the ones near the truth were often among those pruned.  The default since the
        twelfth session (README): on ILC (phones, seeds 1-4, 96 member runs) 38 meet both goals against
        36, 62 converge against 58, 59 keep their truth against 54, with 12 wrong fixes against 10;
        exact dead reckoning 60 against 60; on held-out seeds 5-6 13 against 14 (within the seeds'
        noise); on the synthetic floors (seeds 1, 2) 58 against 54, the same wrong fixes.
    branch_scales, branch_scale_sigma : the children's stride-scale factors (κ → κ·f; the product
        with the offsets) and the σ of the N(0, σ²) prior on log f.
    merge_duplicates_m, branch_parents_factor : at each re-anchoring, children that will move alike
        from then on (the same position to ``merge_duplicates_m``, the same δ to 1° and κ to 0.01:
        a parent's jitter child lands where its neighbour's δ child stands) are merged into one
        (:func:`merge_duplicates`: the best one's past, the group's summed probability), and up to
        ``branch_parents_factor`` × ``max_hypotheses`` / K parents branch before the merge and the
        cap (None: no merging, ``max_hypotheses`` / K parents).  On ILC after 45 m walked 40-65 %
        of a member's hypotheses are such copies.  Measured in the tenth session and not the default
        (README): with stride-scale children (0.95 / 1 / 1.05, σ 0.05; a phone's static stride is
        10-25 % off for some ILC walkers, and a track 10 % short lags 4-5 m behind after 50 m of
        corridor) more members keep their truth, but the goals do not move on ILC and fewer members
        converge on the synthetic floors; merging alone prunes harder (a merged copy's summed
        probability lifts the best, and ``prune_nats`` counts from it) and loses members.
    wall_likelihood : ε_w, the weight of a step through a wall (soft: plans omit doors).
    sigma_db, outlier : σ and ε of the beacon likelihood.
    max_pathloss_db : m_max (None: beacons not heard are no evidence).
    max_hypotheses : a member joins the pair factors at or below this many hypotheses; later kept
        at most this many (the best by belief).
    prune_nats : hypotheses this far below the member's best (log belief) are dropped.
    pair_weight : w, the exponent of the pair likelihoods in BP, ``exp(w M_ab)`` (w < 1 discounts
        evidence that is not independent: errors of the RSS map repeat along a walk).
    prune_on_belief : prune on the BP belief (walls and beacons); False: on the walls alone (loopy
        BP can be overconfident; the cap still keeps the best by belief).
    bp_edge_weight : ρ, the edge weight of tree-reweighted (fractional) BP (0.6; module notes); 1 is
        plain loopy BP, None is ρ = 2/n for the n paired members (the edge appearance probability of
        a spanning tree of the complete team graph).  Messages ``m_ab(x_b) = log Σ_xa exp(M_ab/ρ + u_a + ρ Σ_{c≠b} m_ca −
        (1−ρ) m_ba)``, beliefs ``u_a + ρ Σ_c m_ca`` (Wainwright, Jaakkola & Willsky 2003).
    bp_max_weighted_degree : an option (None, the default: off): cap the total weight ρ·d a member's
        belief gives its d neighbours' messages (the members it exchanged beacons with, heard or
        missed), ρ = min(``bp_edge_weight``, cap / d) (:func:`edge_weight`).  Measured in the thirteenth
        session (``clips locate`` on the teams of ``benchmarks/bench_large_teams.py``, realistic phones,
        150 m walks; both goals / wrong fixes): on building48 teams of 16 (seeds 1-2) with ρ = 0.6
        meet 0 / 21 of 32 (the whole team locks onto placements 27-34 m off), with a cap of 3 (ρ = 0.2)
        18 / 1, with 4.5 (ρ = 0.3, seed 1) 0 / 8; but on building100 a team of 16 (seed 1) meets 4 / 2
        with ρ = 0.6 and 0 / 9 with ρ = 0.2, and teams of 12 on building48 14 / 0 with ρ = 0.6 against
        11 / 2 with the cap.  Not the default: the degree alone does not say when loopy BP fails.
    together_radius_m, together_rounds : an option (None, the default: off): a pair that heard each other
        at most at the open-space loss of ``together_radius_m`` (69.6 dB at 10 m) in ``together_rounds``
        rounds is held together, and BP gives its edge the weight min(ρ, 2 / (1 + s)), s the larger of the
        two members' numbers of such partners (:meth:`JointTeamLocalizer._edge_weights`).  A pair factor of
        two members together is nearly an equality, and over a group of n held together fractional BP's
        beliefs solve b = u + ρ (n − 1) b / 2: the group's evidence counted 2.5 times too often at ρ = 0.6
        and n = 4, with no fixed point from n = 5 (the beliefs run away; tests/test_bp.py), exact at
        ρ = 2 / n.  Measured (nineteenth session, the nine teams of ``coarse_bound``): alone 27 wrong fixes
        against 25, with ``coarse_bound`` 18: the overcounting is real but not what fixes the team wrongly
        (the pair factors of the fine hypotheses, the module notes), so not the default.
    cap_block_m : when the cap ``max_hypotheses`` bites, first the best hypothesis (by belief) of
        every block of about this side (among those the pruning keeps) is kept, then the rest by
        belief: a second mode keeps a foothold, so the evidence can still bring it back (None: by
        belief alone).
    shift_check : a member converges only if the team's placement is not ambiguous: moving the whole
        team (each paired member's most probable track) by any shift beyond ``converge_radius_m``
        must leave the unshifted placement ``shift_mass`` of the probability (a flat prior on
        the shift; N(0, cell²) when a member of the team was placed on a known entry point)
        (:func:`clips_fusion.ambiguity.rigid_shift_mass`); after a failed check the member is
        checked again once it has walked ``shift_recheck_m`` more (module notes; False: the
        credible radius alone).
    shift_absolute_walls : when more than this share (0.2) of the team's most probable positions lie off
        the accessible cells, the shift check scores every wall crossing and point off the plan of the
        shifted team against the unshifted team's own (:func:`clips_fusion.ambiguity.rigid_shift_mass`,
        ``absolute_walls``), so a shift that takes the tracks out of the walls beats the placement; below
        it (and with None) only the crossings a shift adds count, as before.  Why (nineteenth session,
        benchmarks/bench_team_entry.py): teams that entered together were fixed 15-35 m off with their
        tracks through walls, and every check passed with no other shift scored (a placement that does
        not fit the walls was only compared with shifts that fit them worse still).  Scoring every
        crossing always withheld 23 of those 25 wrong fixes but cost ILC area teams 1 and 2 goals (seeds
        1, 2: tracks through doors the plan omits); from 20 % off the plan it withholds 20 of 25 (the
        three right fixes kept) and ILC (seeds 1, 2) and the synthetic floors are unchanged.
    shift_mass : the share of the probability the unshifted placement must keep (0.9), apart from
        ``converge_mass`` (the share of the belief within ``converge_radius_m``): the two are different
        questions, how sure the engine is where a member is on its track, and whether the whole
        team could be somewhere else.
    shift_max_m : the largest shift the check scores (None: any shift that keeps a cell on the plan).
    bp_iterations, bp_damping : loopy BP sweeps per update (at most) and the damping of the messages.
        20 since the eleventh session (8 before; a sweep is cheap since :mod:`clips_fusion.bp`): after 8
        sweeps the warm-started messages had not settled (the largest still moved by 0.6 nats, median over
        the BP updates of a demo-style team).  On ILC (phones, seeds 1-4, 96 member runs) 36 meet both
        goals against 33, with 11 wrong fixes against 13; exact dead reckoning 60 against 60; on the
        synthetic floors the same goals and one wrong fix fewer; about 10-40 % more time (demo ~15 s, ~11 s).
    bp_tolerance_nats : a BP update stops early once no message moves by more than this.
    bp_every_rounds : run BP after every this many beacon rounds (and on demand).
    converge_radius_m, converge_mass, converge_hold, release_radius_m : the convergence rule: a
        member converges when ``converge_mass`` (0.8) of its belief lies within
        ``converge_radius_m`` of the centre for ``converge_hold`` events in a row (and the shift
        check passes); it is released above ``release_radius_m``.  0.8 rather than the paper
        engine's 0.9 (seventh session; the README's ILC and synthetic tables): fractional BP spreads the
        belief over the hypotheses next to the truth, and with exact dead reckoning members sat at
        80-85 % within 3 m for tens of metres with an error of about 1 m.
    candidate_mass : the reported candidate cells (``n_candidates``, the FCR) are the fewest cells
        holding this share of the belief (0.9, as the paper's engine reports them).
    release_hold : a converged member is released once its credible radius exceeds
        ``release_radius_m`` at this many events in a row (1: at the first).  Measured in the twelfth
        session and not the default (ILC, phones, seeds 1-4, 96 member runs; README): 3 meets both goals
        for 39 members against 36 but makes 14 wrong fixes against 10 (a release radius of 8 m: 40 and 20).
    release_on_jump : a converged member is released when its reported centre moves farther than
        it can have walked since the previous update (1.5 × the distance walked, plus
        ``release_radius_m`` and a cell): its belief has left the fix for another place (the
        hypotheses at the fix died at a wall), which must be earned again (hold and shift check).
        Without it the credible radius alone releases, and a fix that teleports 100 m onto a
        small, tight set stays "converged" (ILC area team 1, seed 1, member w3: 12.7 m off, then
        118 m at its last event).
    beacons_at_round : score a round's beacons where each hypothesis is at the round
        (:meth:`JointTeamLocalizer.walked_since`: its last event's position plus the part of a cell
        walked since, a cell in a wall falling back to the event's), and the rigid-shift check's
        tracks there too; False (default): at the last displacement event, up to a cell back.
        Without ``walked_since`` the two are the same.  Measured on ILC site2/F4
        (benchmarks/bench_locate_ilc.py, seeds 1-3, both team sets, 72 member runs): both goals met
        for 52 runs with exact dead reckoning against 45, but 21 with the phones against 26 (one
        area team of seed 2 kept a wrong mode 40-74 m off), so it is an option.
    """

    heading_offsets_deg: tuple[float, ...] = (-30.0, -15.0, 0.0, 15.0, 30.0)
    start_spacing_m: float | None = None
    branch_jitter_m: float | None = None
    coarse_pairs: bool = True
    coarse_prune_on_belief: bool = True
    coarse_refine: bool | None = None
    coarse_prune_nats: float | None = None
    coarse_bound: bool = False
    heading_prior_deg: float = 15.0
    regrid_gap_s: float | None = 20.0
    branch_every_m: float | None = 20.0
    branch_offsets_deg: tuple[float, ...] = (-5.0, 0.0, 5.0)
    branch_sigma_deg: float = 8.0
    branch_scales: tuple[float, ...] = (1.0,)
    branch_scale_sigma: float = 0.04
    merge_duplicates_m: float | None = None
    branch_parents_factor: float = 1.0
    wall_likelihood: float = 0.3
    sigma_db: float = 6.0
    outlier: float = 0.05
    max_pathloss_db: float | None = None
    max_hypotheses: int = 2000
    prune_nats: float = 12.0
    prune_on_belief: bool = False
    pair_weight: float = 1.0
    bp_edge_weight: float | None = 0.6
    bp_max_weighted_degree: float | None = None
    together_radius_m: float | None = None
    together_rounds: int = 3
    cap_block_m: float | None = None
    shift_check: bool = True
    shift_absolute_walls: float | None = 0.2
    shift_max_m: float | None = None
    shift_recheck_m: float = 5.0
    shift_mass: float = 0.9
    bp_iterations: int = 20
    bp_damping: float = 0.5
    bp_every_rounds: int = 3
    bp_tolerance_nats: float = 1e-3
    converge_radius_m: float = 3.0
    converge_mass: float = 0.8
    candidate_mass: float = 0.9
    converge_hold: int = 3
    release_radius_m: float = 5.0
    release_hold: int = 1
    branch_when_few: bool = True
    beacons_at_round: bool = False
    release_on_jump: bool = True

    def __post_init__(self):
        if not self.heading_offsets_deg or not all(math.isfinite(d) and -90 <= d <= 90 for d in self.heading_offsets_deg):
            raise ValueError(f"heading_offsets_deg = {self.heading_offsets_deg!r}: give 1 or more offsets in [-90, 90] degrees")
        checks = (("heading_prior_deg", self.heading_prior_deg, 0.1, 180), ("wall_likelihood", self.wall_likelihood, 0.0, 1.0),
                  ("sigma_db", self.sigma_db, 0.1, 30), ("outlier", self.outlier, 0.0, 0.5),
                  ("prune_nats", self.prune_nats, 1.0, 100), ("bp_tolerance_nats", self.bp_tolerance_nats, 0.0, 10.0), ("pair_weight", self.pair_weight, 0.01, 1.0), ("bp_damping", self.bp_damping, 0.0, 0.95),
                  ("converge_radius_m", self.converge_radius_m, 0.1, 100), ("converge_mass", self.converge_mass, 0.5, 1.0),
                  ("shift_mass", self.shift_mass, 0.5, 1.0), ("candidate_mass", self.candidate_mass, 0.5, 1.0),
                  ("release_radius_m", self.release_radius_m, self.converge_radius_m, 1000))
        for name, v, lo, hi in checks:
            if not (math.isfinite(v) and lo <= v <= hi):
                raise ValueError(f"{name} = {v!r} must be in [{lo}, {hi}]")
        for name, v, lo in (("max_hypotheses", self.max_hypotheses, 10), ("bp_iterations", self.bp_iterations, 1),
                            ("bp_every_rounds", self.bp_every_rounds, 1), ("converge_hold", self.converge_hold, 1),
                            ("release_hold", self.release_hold, 1)):
            if int(v) != v or v < lo:
                raise ValueError(f"{name} = {v!r} must be an integer >= {lo}")
        if self.branch_every_m is not None and not (math.isfinite(self.branch_every_m) and self.branch_every_m >= 2.0):
            raise ValueError(f"branch_every_m = {self.branch_every_m!r} must be >= 2 m or None")
        if not self.branch_offsets_deg or not all(math.isfinite(d) and -45 <= d <= 45 for d in self.branch_offsets_deg):
            raise ValueError(f"branch_offsets_deg = {self.branch_offsets_deg!r}: give 1 or more offsets in [-45, 45] degrees")
        if not (math.isfinite(self.branch_sigma_deg) and self.branch_sigma_deg > 0):
            raise ValueError(f"branch_sigma_deg = {self.branch_sigma_deg!r} must be > 0 degrees")
        if self.branch_jitter_m is not None and not (math.isfinite(self.branch_jitter_m) and 0 <= self.branch_jitter_m <= 10):
            raise ValueError(f"branch_jitter_m = {self.branch_jitter_m!r} must be in [0, 10] m or None (one cell)")
        if self.start_spacing_m is not None and not (math.isfinite(self.start_spacing_m) and 0 < self.start_spacing_m <= 100):
            raise ValueError(f"start_spacing_m = {self.start_spacing_m!r} must be in (0, 100] m or None")
        if self.merge_duplicates_m is not None and not (math.isfinite(self.merge_duplicates_m) and 0 < self.merge_duplicates_m <= 10):
            raise ValueError(f"merge_duplicates_m = {self.merge_duplicates_m!r} must be in (0, 10] m or None (no merging)")
        if not (math.isfinite(self.branch_parents_factor) and 1 <= self.branch_parents_factor <= 10):
            raise ValueError(f"branch_parents_factor = {self.branch_parents_factor!r} must be in [1, 10]")
        if self.bp_edge_weight is not None and not (math.isfinite(self.bp_edge_weight) and 0.05 <= self.bp_edge_weight <= 1.0):
            raise ValueError(f"bp_edge_weight = {self.bp_edge_weight!r} must be in [0.05, 1] or None (2/n)")
        if self.bp_max_weighted_degree is not None and not (math.isfinite(self.bp_max_weighted_degree)
                                                            and 0.5 <= self.bp_max_weighted_degree <= 100):
            raise ValueError(f"bp_max_weighted_degree = {self.bp_max_weighted_degree!r} must be in [0.5, 100] or None (no cap)")
        if self.shift_max_m is not None and not (math.isfinite(self.shift_max_m) and self.shift_max_m > 0):
            raise ValueError(f"shift_max_m = {self.shift_max_m!r} must be a positive number of metres or None")
        if not (math.isfinite(self.shift_recheck_m) and self.shift_recheck_m > 0):
            raise ValueError(f"shift_recheck_m = {self.shift_recheck_m!r} must be a positive number of metres")
        if self.coarse_prune_nats is not None and not (math.isfinite(self.coarse_prune_nats) and 1.0 <= self.coarse_prune_nats <= 100):
            raise ValueError(f"coarse_prune_nats = {self.coarse_prune_nats!r} must be in [1, 100] or None (prune_nats)")
        if not (self.coarse_refine is None or isinstance(self.coarse_refine, bool)):
            raise ValueError(f"coarse_refine = {self.coarse_refine!r} must be true, false or null (from {COARSE_REFINE_MIN_MEMBERS} members)")
        if self.cap_block_m is not None and not (math.isfinite(self.cap_block_m) and self.cap_block_m > 0):
            raise ValueError(f"cap_block_m = {self.cap_block_m!r} must be a positive number of metres or None")
        if self.shift_absolute_walls is not None and not (math.isfinite(self.shift_absolute_walls)
                                                          and 0 <= self.shift_absolute_walls < 1):
            raise ValueError(f"shift_absolute_walls = {self.shift_absolute_walls!r} must be a share in [0, 1) or None")
        if self.together_radius_m is not None and not (math.isfinite(self.together_radius_m) and 1 <= self.together_radius_m <= 100):
            raise ValueError(f"together_radius_m = {self.together_radius_m!r} must be in [1, 100] m or None")
        if int(self.together_rounds) != self.together_rounds or self.together_rounds < 1:
            raise ValueError(f"together_rounds = {self.together_rounds!r} must be an integer >= 1")
        if self.regrid_gap_s is not None and not (math.isfinite(self.regrid_gap_s) and self.regrid_gap_s > 0):
            raise ValueError(f"regrid_gap_s = {self.regrid_gap_s!r} must be a positive number of seconds or None")


def edge_weight(bp_edge_weight: float | None, n_members: int, max_weighted_degree: float | None = None,
                degree: int = 0) -> float:
    """ρ, the edge weight of fractional BP over a team graph of ``n_members`` (:class:`JointParams`).

    ``bp_edge_weight`` (None: 2/n, the edge appearance probability of a spanning tree of the complete
    graph on n members; 1 for n ≤ 2), then at most ``max_weighted_degree / degree``: a member's belief
    ``u_a + ρ Σ_c m_ca`` counts its ``degree`` neighbours' messages with a total weight ρ·degree of at
    most ``max_weighted_degree`` (None: no cap)."""
    rho = (2.0 / n_members if n_members > 2 else 1.0) if bp_edge_weight is None else float(bp_edge_weight)
    if max_weighted_degree is not None and degree > 0:
        rho = min(rho, float(max_weighted_degree) / degree)
    return rho


def _by_pair(obs, pairs) -> dict:
    """A round's beacons ``(receiver, sender, m_db)`` grouped by the key of ``pairs`` they belong to
    (either orientation; the path loss is symmetric), in the order first heard."""
    out: dict = {}
    for (j, i, m_db) in obs:
        key = (i, j) if (i, j) in pairs else (j, i)
        if key in pairs:
            out.setdefault(key, []).append(m_db)
    return out


# ----------------------------------------------------------------------------- geometry


def start_blocks(floorplan: FloorPlan, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Blocks of ``k x k`` cells: the block of every accessible cell (n,), and each block's central
    cell (B,): its accessible cell nearest the mean of its accessible cells (ties: lowest index)."""
    n = floorplan.n_accessible
    rc = floorplan.accessible_rc
    block = (rc[:, 0] // k) * (rc[:, 1].max() // k + 1) + rc[:, 1] // k
    _, inv = np.unique(block, return_inverse=True)
    cnt = np.bincount(inv)
    mean = np.stack([np.bincount(inv, weights=rc[:, j]) / cnt for j in (0, 1)], axis=1)
    d2 = ((rc - mean[inv]) ** 2).sum(axis=1)
    order = np.lexsort((np.arange(n), d2, inv))  # by block, then distance to the block's mean
    first = order[np.r_[True, inv[order][1:] != inv[order][:-1]]]
    return inv.reshape(-1), first


def start_cells(floorplan: FloorPlan, spacing_m: float | None) -> np.ndarray:
    """Accessible cells where a member's walk may start: every cell (``spacing_m`` None), or one
    per block of ``k x k`` cells, ``k = round(spacing_m / cell_m)``: the block's accessible cell
    nearest the mean of its accessible cells (so a corridor one cell wide keeps a start in every
    block it crosses).  Sorted cell indices."""
    k = 1 if spacing_m is None else max(1, int(round(spacing_m / floorplan.cell_m)))
    if k == 1:
        return np.arange(floorplan.n_accessible)
    return np.sort(start_blocks(floorplan, k)[1])


def _rotate(dxy: np.ndarray, delta_rad: np.ndarray) -> np.ndarray:
    """Rotate vectors (…, 2) clockwise by δ (a heading offset: heading θ → θ + δ)."""
    c, s = np.cos(delta_rad), np.sin(delta_rad)
    return np.stack([c * dxy[..., 0] + s * dxy[..., 1], -s * dxy[..., 0] + c * dxy[..., 1]], axis=-1)


def duplicate_groups(xy_m: np.ndarray, delta_rad: np.ndarray, scale: np.ndarray, merge_m: float,
                     merge_deg: float = 1.0, merge_scale: float = 0.01) -> np.ndarray:
    """Label hypotheses that will move alike from now on: the same position to ``merge_m``, the
    same heading offset δ to ``merge_deg`` and the same stride scale κ to ``merge_scale`` (a
    quantised key; returns one group label per hypothesis, 0 .. G-1)."""
    xy = np.asarray(xy_m, float).reshape(-1, 2)
    key = np.stack([np.floor(xy[:, 0] / merge_m), np.floor(xy[:, 1] / merge_m),
                    np.round(np.degrees(np.asarray(delta_rad, float)) / merge_deg),
                    np.round(np.asarray(scale, float) / merge_scale)], axis=1)
    return np.unique(key, axis=0, return_inverse=True)[1].reshape(-1)


def merge_duplicates(groups: np.ndarray, unary: np.ndarray, belief: np.ndarray | None = None):
    """Merge each group of hypotheses into one: ``(rep, unary, belief)``.

    ``rep`` is, for each group, its member of the highest score (the belief if given, else the
    unary; the first on a tie), whose past (histories, pair rows, messages) the merged hypothesis
    keeps; its unary (and belief) is the group's log-sum-exp, ``log Σ_{h∈g} exp u_h``, so the
    group's probability mass is kept (its members' futures are one; their pasts, which the pair
    matrices hold, are the best one's: an approximation where they differ).  ``rep`` sorted, the
    merged scores in its order."""
    g = np.asarray(groups).reshape(-1)
    u = np.asarray(unary, float).reshape(-1)
    score = u if belief is None else np.asarray(belief, float).reshape(-1)
    order = np.lexsort((-score, g))  # by group, best first
    first = order[np.r_[True, g[order][1:] != g[order][:-1]]]
    rep = np.sort(first)
    gid = g[rep]

    def lse(v):
        top = np.full(g.max() + 1, -np.inf)
        np.maximum.at(top, g, v)
        tot = np.zeros(g.max() + 1)
        np.add.at(tot, g, np.exp(v - top[g]))
        return (top + np.log(tot))[gid]

    return rep, lse(u), None if belief is None else lse(np.asarray(belief, float).reshape(-1))


def merge_duplicates_reference(groups, unary, belief=None):
    """Reference only: :func:`merge_duplicates` as a plain loop over the groups."""
    g = [int(v) for v in np.asarray(groups).reshape(-1)]
    u = [float(v) for v in np.asarray(unary).reshape(-1)]
    b = None if belief is None else [float(v) for v in np.asarray(belief).reshape(-1)]
    score = u if b is None else b
    members: dict[int, list[int]] = {}
    for i, gi in enumerate(g):
        members.setdefault(gi, []).append(i)

    def lse(v, idx):
        top = max(v[i] for i in idx)
        return top + math.log(sum(math.exp(v[i] - top) for i in idx))

    reps, uu, bb = [], [], []
    for idx in members.values():
        best = idx[0]
        for i in idx[1:]:
            if score[i] > score[best]:
                best = i
        reps.append(best)
        uu.append(lse(u, idx))
        if b is not None:
            bb.append(lse(b, idx))
    order = np.argsort(reps, kind="stable")
    return (np.asarray(reps, int)[order], np.asarray(uu)[order], None if b is None else np.asarray(bb)[order])


def segment_hits_wall(floorplan: FloorPlan, a_xy_m: np.ndarray, b_xy_m: np.ndarray, step_m: float | None = None) -> np.ndarray:
    """Whether each segment ``a → b`` (k, 2) touches a point off the accessible cells (k,) bool.

    Sampled every ``step_m`` (default a quarter cell) including both ends; vectorised."""
    a = np.asarray(a_xy_m, float).reshape(-1, 2)
    b = np.asarray(b_xy_m, float).reshape(-1, 2)
    step = floorplan.cell_m / 4.0 if step_m is None else float(step_m)
    n = int(max(1, math.ceil(float(np.hypot(*(b - a).T).max(initial=0.0)) / step)))
    f = np.linspace(0.0, 1.0, n + 1)
    pts = a[:, None, :] + f[None, :, None] * (b - a)[:, None, :]
    cells = floorplan.cell_index_at_xy(pts.reshape(-1, 2)).reshape(len(a), n + 1)
    return (cells < 0).any(axis=1)


def segment_hits_wall_reference(floorplan: FloorPlan, a_xy_m, b_xy_m, step_m: float | None = None) -> np.ndarray:
    """Plain reference of :func:`segment_hits_wall` (one segment, one point at a time)."""
    a = np.asarray(a_xy_m, float).reshape(-1, 2)
    b = np.asarray(b_xy_m, float).reshape(-1, 2)
    step = floorplan.cell_m / 4.0 if step_m is None else float(step_m)
    longest = max((math.hypot(*(q - p)) for p, q in zip(a, b)), default=0.0)
    n = int(max(1, math.ceil(longest / step)))
    out = []
    for p, q in zip(a, b):
        hit = False
        for k in range(n + 1):
            x = p + (q - p) * (k / n)
            if int(floorplan.cell_index_at_xy(x[None, :])[0]) < 0:
                hit = True
                break
        out.append(hit)
    return np.array(out, dtype=bool)


def diverse_top(score: np.ndarray, block: np.ndarray, cap: int) -> np.ndarray:
    """Indices (sorted) of the ``cap`` entries to keep: the best of every block first (at most
    ``cap // 2`` blocks, the best blocks first), then the rest by score.

    A plain top-``cap`` by score keeps only the leading mode once the belief is sure of it; this
    keeps a foothold (one hypothesis per block) for the others, so evidence that comes later can
    still bring the right one back.  Ties go to the lower index."""
    score = np.asarray(score)
    order = np.argsort(-score, kind="stable")
    if cap >= len(order):
        return np.arange(len(order))
    _, first = np.unique(np.asarray(block)[order], return_index=True)  # each block's best, in score order
    first = np.sort(first)[: cap // 2]
    rest = np.ones(len(order), bool)
    rest[first] = False
    return np.sort(np.concatenate([order[first], order[rest][: cap - len(first)]]))


@dataclass(frozen=True)
class SmoothedTrack:
    """Where a member was at every beacon round, given the whole mission (see :func:`ancestral_mean`).

    ``t_s`` (R,) the rounds' times; ``xy_m`` (R, 2) the estimate, NaN where no hypothesis has a
    position; ``spread_m`` (R,) the weighted RMS distance of the hypotheses' positions from it."""

    member: str
    t_s: np.ndarray
    xy_m: np.ndarray
    spread_m: np.ndarray


def ancestral_mean(hist_xy: np.ndarray, weights: np.ndarray, rounds_per_chunk: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The smoothed position of a member at every past round, and the spread about it.

    Each hypothesis carries the positions its lineage had at every round (``hist_xy`` (H, R, 2),
    NaN before it existed; a child re-anchored at a branching inherits its parent's past), so the
    final belief ``w_h`` over hypotheses is also a belief over whole tracks, and

        x̂(t_r) = Σ_h w_h x_h(t_r) / Σ_h w_h,     s(t_r)² = Σ_h w_h ‖x_h(t_r) − x̂(t_r)‖² / Σ_h w_h

    (over the hypotheses with a position at round r) is the smoothed estimate of round r: every
    later wall and beacon has shaped it, as the ancestry of a particle filter is its fixed-interval
    smoother (cf. :mod:`pdr.map_matching`).  Returns ``(xy (R, 2), spread (R,))``, NaN where no
    hypothesis has a position.  The rounds are taken ``rounds_per_chunk`` at a time (None: about
    2·10⁶ positions a chunk), so an hour's mission does not need the whole history in float64."""
    hist = np.asarray(hist_xy)
    w = np.asarray(weights, dtype=np.float64).reshape(-1)
    if hist.ndim != 3 or hist.shape[2] != 2 or hist.shape[0] != w.shape[0]:
        raise ValueError(f"hist_xy {hist.shape} must be (H, R, 2) with H = len(weights) = {w.shape[0]}")
    R = hist.shape[1]
    xy, spread = np.full((R, 2), np.nan), np.full(R, np.nan)
    chunk = max(1, 2_000_000 // max(1, hist.shape[0])) if rounds_per_chunk is None else int(rounds_per_chunk)
    if chunk < 1:
        raise ValueError(f"rounds_per_chunk = {rounds_per_chunk!r} must be >= 1 or None")
    for r0 in range(0, R, chunk):
        H = hist[:, r0:r0 + chunk].astype(np.float64)
        ok = np.isfinite(H).all(axis=2)  # (H, r)
        ww = np.where(ok, w[:, None], 0.0)
        tot = ww.sum(axis=0)
        X = np.where(ok[..., None], H, 0.0)
        has = tot > 0
        with np.errstate(invalid="ignore", divide="ignore"):
            m = (ww[..., None] * X).sum(axis=0) / tot[:, None]
            d2 = np.where(ok, ((X - m[None]) ** 2).sum(axis=2), 0.0)
            sp = np.sqrt((ww * d2).sum(axis=0) / tot)
        xy[r0:r0 + chunk][has], spread[r0:r0 + chunk][has] = m[has], sp[has]
    return xy, spread


def ancestral_mean_reference(hist_xy, weights) -> tuple[np.ndarray, np.ndarray]:
    """Plain reference of :func:`ancestral_mean`: one round and one hypothesis at a time."""
    H = np.asarray(hist_xy, dtype=float)
    w = np.asarray(weights, dtype=float)
    R = H.shape[1]
    xy, spread = np.full((R, 2), np.nan), np.full(R, np.nan)
    for r in range(R):
        sw, sx, sy = 0.0, 0.0, 0.0
        for h in range(H.shape[0]):
            if np.isfinite(H[h, r]).all():
                sw, sx, sy = sw + w[h], sx + w[h] * H[h, r, 0], sy + w[h] * H[h, r, 1]
        if sw > 0:
            xy[r] = sx / sw, sy / sw
            spread[r] = math.sqrt(sum(w[h] * ((H[h, r, 0] - xy[r, 0]) ** 2 + (H[h, r, 1] - xy[r, 1]) ** 2)
                                      for h in range(H.shape[0]) if np.isfinite(H[h, r]).all()) / sw)
    return xy, spread


# ----------------------------------------------------------------------------- state


@dataclass
class _Hyps:
    """One member's hypotheses (plain arrays, one row per hypothesis)."""

    anchor_xy: np.ndarray  # (H, 2) s_h
    anchor_p: np.ndarray  # (H, 2) P_a(t_h)
    delta: np.ndarray  # (H,) rad
    scale: np.ndarray  # (H,) κ, stride scale
    unary: np.ndarray  # (H,) log
    xy: np.ndarray  # (H, 2) current x_h(t)
    cell: np.ndarray  # (H,) last accessible cell of x_h
    hist: np.ndarray  # (H, R) cell at every past round (-1 before the member joined)
    hist_xy: np.ndarray  # (H, R, 2) float32 position x_h at every past round (NaN before), for shift_check
    hist_lead: np.ndarray  # (H, R, 2) float16 what x_h had walked since its last event at each round (walked_since)

    def take(self, idx: np.ndarray) -> "_Hyps":
        return _Hyps(*(getattr(self, f.name)[idx] for f in fields(self)))

    def at(self, p: np.ndarray) -> np.ndarray:
        """x_h(t) = s_h + κ_h R(δ_h) (P(t) − P(t_h)) for the dead-reckoned position ``p`` = P(t), (H, 2)."""
        return self.anchor_xy + self.scale[:, None] * _rotate(p[None, :] - self.anchor_p, self.delta)

    def record_round(self, lead_xy: np.ndarray | None = None, cell: np.ndarray | None = None) -> None:
        """Append the current cell and position as the newest round of the histories; ``lead_xy``:
        the positions at the round's own time (:meth:`at` ``P + lead``), kept beside them;
        ``cell``: the cells to record instead of ``self.cell`` (where the round's beacons are scored)."""
        self.hist = np.concatenate([self.hist, (self.cell if cell is None else cell)[:, None].astype(np.int32)], axis=1)
        self.hist_xy = np.concatenate([self.hist_xy, self.xy[:, None, :].astype(np.float32)], axis=1)
        lead = np.zeros_like(self.xy) if lead_xy is None else lead_xy - self.xy
        self.hist_lead = np.concatenate([self.hist_lead, lead[:, None, :].astype(np.float16)], axis=1)

    def __len__(self) -> int:
        return len(self.delta)


@dataclass
class _JMember:
    name: str
    hyps: _Hyps
    p: np.ndarray = field(default_factory=lambda: np.zeros(2))  # P_a(t), dead-reckoned from (0, 0)
    lead: np.ndarray = field(default_factory=lambda: np.zeros(2))  # walked since the last event (walked_since)
    t_last_s: float = -np.inf
    walked_m: float = 0.0
    walked_at_branch_m: float = 0.0
    paired: bool = False  # in the pair factors with its own hypotheses
    unit: np.ndarray | None = None  # coarse: the unit of each hypothesis (H,); None: not coarse
    reps: "_Hyps | None" = None  # coarse: each unit's representative track (U rows)
    unit_k: int = 0  # coarse: the side of its units' start blocks, cells
    belief: np.ndarray | None = None  # log marginal (H,), from BP (None: unary only)
    hold: int = 0
    latched: bool = False
    wide: int = 0  # while converged: events in a row with the credible radius above release_radius_m
    anchored: bool = False  # placed on a known position (set_position)
    shift_failed_at_m: float | None = None  # walked when the rigid-shift check last failed
    distance_at_convergence_m: float | None = None
    fix_xy: tuple[float, float] | None = None  # while converged: the reported centre at the last update (release_on_jump)
    fix_walked_m: float = 0.0  # and the distance walked then
    heard: int = 0
    n_scans: int = 0


class JointTeamLocalizer:
    """Online joint localization of a team (see the module docstring for the model).

    The same event interface as :class:`clips_fusion.team.TeamLocalizer`: ``join``,
    ``displacement(member, Displacement)``, ``beacon_round(t_s, pathloss_db)`` with
    ``pathloss_db[receiver][sender]`` in dB, ``set_position`` for a known entry point, and
    ``state(member)`` → :class:`clips_fusion.team.MemberState`.

    Attributes
    ----------
    floorplan : FloorPlan
    rssmap : the RSS map (``pathloss_db(u, v)`` over accessible cells); None after :meth:`release_rssmap`.
    params : JointParams
    pair : dict ``(a, b) -> M_ab`` (H_a, H_b), the summed pairwise log-likelihoods.
    rounds : list of ``(t_s, [(receiver, sender, m_db or None), ...])``, every round so far.
    """

    def __init__(self, floorplan: FloorPlan, rssmap, params: JointParams | None = None):
        self.floorplan = floorplan
        self.rssmap = rssmap
        self.params = params or JointParams()
        self.members: dict[str, _JMember] = {}
        self.pair: dict[tuple[str, str], np.ndarray] = {}
        self.msgs: dict[tuple[str, str], np.ndarray] = {}
        # (receiver, sender) -> the link's censoring threshold, where the phones' radios differ
        # (clips_fusion.radio.link_max_pathloss_db); other links: params.max_pathloss_db
        self.link_max_pathloss_db: dict[tuple[str, str], float] = {}
        self.rounds: list[tuple[float, list]] = []
        self._heard_pairs: set[frozenset] = set()  # the pairs with a beacon (heard or missed) in some round
        self._near_rounds: dict[frozenset, int] = {}  # together_radius_m: rounds in which the pair heard each other near
        self.bp_rho: float | None = None  # ρ of the last BP update (edge_weight)
        self.pair_bytes_high = 0  # the most bytes the pair matrices have held at a BP update (_bp's memory)
        self._rounds_since_bp = 0
        self._dirty = False
        self._views: dict[str, MemberState] = {}
        self._summaries: dict[str, tuple] = {}  # member -> _summary, until the next event
        self.shift_checks: list[tuple] = []  # (member, walked m, mass, best other shift m, margin nats) of every check
        self._cap_blocks: tuple | None = None  # (k, block of every accessible cell) for cap_block_m
        self._Lq: np.ndarray | None = None  # path loss quantised to LOSS_STEP_DB (uint16), built on first use
        self._L0 = 0.0
        self._levels_db: np.ndarray | None = None  # the path loss of each quantisation level
        self._Lq_bounds: dict[int, tuple] = {}  # coarse_bound: radius -> (lo1, hi1, lo2, hi2), _pathloss_bounds
        self._lq_tried = False
        self._deltas = np.radians(np.asarray(self.params.heading_offsets_deg, float))
        self._blocks: dict[int, tuple[np.ndarray, np.ndarray]] = {}  # coarse_refine: start_blocks by side
        self._log_prior = -0.5 * (np.asarray(self.params.heading_offsets_deg, float) / self.params.heading_prior_deg) ** 2
        self._log_wall = math.log(self.params.wall_likelihood) if self.params.wall_likelihood > 0 else -50.0

    # ------------------------------------------------------------------ membership

    def _fresh(self, starts_xy: np.ndarray, p: np.ndarray, base_unary: np.ndarray, base_hist: np.ndarray,
               base_cell: np.ndarray) -> _Hyps:
        """Hypotheses for every (start, δ) pair: starts (S, 2) with their unary and history rows."""
        S, K = len(starts_xy), len(self._deltas)
        rep = lambda a: np.repeat(a, K, axis=0)  # noqa: E731
        return _Hyps(anchor_xy=rep(starts_xy), anchor_p=np.tile(p, (S * K, 1)), delta=np.tile(self._deltas, S),
                     scale=np.ones(S * K), unary=rep(base_unary) + np.tile(self._log_prior, S), xy=rep(starts_xy), cell=rep(base_cell),
                     hist=rep(base_hist), hist_xy=np.full((S * K, base_hist.shape[1], 2), np.nan, np.float32),
                     hist_lead=np.zeros((S * K, base_hist.shape[1], 2), np.float16))

    def join(self, member: str, t_s: float = 0.0) -> None:
        """Add ``member`` anywhere on the accessible cells, with every heading offset."""
        if member in self.members:
            raise ValueError(f"member {member!r} joined twice")
        cells = start_cells(self.floorplan, self.params.start_spacing_m)
        xy = self.floorplan.cell_xy_m[cells]
        n = len(xy)
        hyps = self._fresh(xy, np.zeros(2), np.zeros(n), np.full((n, len(self.rounds)), -1, np.int32), cells)
        m = self.members[member] = _JMember(member, hyps, t_last_s=float(t_s))
        if self.params.coarse_pairs and len(hyps) > self.params.max_hypotheses:
            self._enter_coarse(m, cells)
        self._after_change(member)

    def _enter_coarse(self, m: _JMember, cells: np.ndarray) -> None:
        """Units (start block x δ) for a member that starts with too many hypotheses."""
        K = len(self._deltas)
        k = 1
        while True:
            block, centre = start_blocks(self.floorplan, k)
            if len(centre) * K <= self.params.max_hypotheses or len(centre) == 1:
                break
            k += 1
        used, inv = np.unique(block[cells], return_inverse=True)  # blocks that hold a start
        m.unit_k = k
        m.unit = inv.reshape(-1).repeat(K) * K + np.tile(np.arange(K), len(cells))  # _fresh's order: start-major
        c = centre[used]
        m.reps = self._fresh(self.floorplan.cell_xy_m[c], np.zeros(2), np.zeros(len(c)),
                             np.full((len(c), len(self.rounds)), -1, np.int32), c)
        self._pair_with_team(m.name)
        self._dirty = True

    def set_position(self, member: str, cell: int, *, t_s: float | None = None) -> MemberState:
        """A known position (an entry point): every hypothesis of ``member`` restarts on ``cell``."""
        m = self._get(member)
        xy = self.floorplan.cell_xy_m[int(cell)][None, :]
        hist = np.full((1, len(self.rounds)), -1, np.int32)
        m.hyps = self._fresh(xy, m.p.copy(), np.zeros(1), hist, np.array([int(cell)]))
        m.belief = None
        m.anchored = True
        m.walked_at_branch_m = m.walked_m  # the next branching counts from the known position
        self._drop_pairs(member)
        self._after_change(member)
        return self.state(member)

    def _get(self, member: str) -> _JMember:
        if member not in self.members:
            raise KeyError(f"no member {member!r}; members: {', '.join(self.members) or '(none)'}")
        return self.members[member]

    def _drop_pairs(self, member: str) -> None:
        m = self.members[member]
        m.paired = False
        m.unit = m.reps = None
        for key in [k for k in self.pair if member in k]:
            del self.pair[key]
        for key in [k for k in self.msgs if member in k]:
            del self.msgs[key]

    # ------------------------------------------------------------------ events

    def displacement(self, member: str, displacement: Displacement) -> MemberState:
        """Move every hypothesis of ``member`` by the event (rotated by its δ); walls weigh it."""
        m = self._get(member)
        d = displacement
        pr = self.params
        if pr.regrid_gap_s is not None and float(d.t_s) - m.t_last_s - 2.0 > pr.regrid_gap_s and m.walked_m > 0:
            self._regrid(m)
        elif pr.branch_every_m is not None and m.paired and (m.walked_m - m.walked_at_branch_m >= pr.branch_every_m
                                                             or self._holds_few(m)):
            self._regrid(m, relative=True)
        m.p = m.p + np.array([d.dx_m, d.dy_m], float)
        m.lead = np.zeros(2)
        m.t_last_s = float(d.t_s)
        m.walked_m += d.length_m
        h = m.hyps
        new_xy = h.at(m.p)
        hit = segment_hits_wall(self.floorplan, h.xy, new_xy)
        h.unary = h.unary + np.where(hit, self._log_wall, 0.0)
        h.xy = new_xy
        c = self.floorplan.cell_index_at_xy(new_xy)
        h.cell = np.where(c >= 0, c, h.cell)
        if m.belief is not None:
            m.belief = m.belief + np.where(hit, self._log_wall, 0.0)
        if m.reps is not None:
            r = m.reps
            r.xy = r.at(m.p)
            c = self.floorplan.cell_index_at_xy(r.xy)
            r.cell = np.where(c >= 0, c, r.cell)
        self._prune(m)
        self._after_change(member)
        self._update_convergence(m)
        return self.state(member)

    def _holds_few(self, m: _JMember) -> bool:
        """``branch_when_few``: the member holds so few hypotheses that all their children fit under the cap,
        and it has walked a cell since its last re-anchoring."""
        pr = self.params
        if not pr.branch_when_few or m.walked_m - m.walked_at_branch_m < self.floorplan.cell_m:
            return False
        k = len(pr.branch_offsets_deg) * len(pr.branch_scales) + (4 if pr.branch_jitter_m != 0 else 0)
        return len(m.hyps) * k <= pr.max_hypotheses

    def _regrid(self, m: _JMember, relative: bool = False) -> None:
        """Re-anchor every hypothesis where it stands, with children over heading offsets.

        After a long stop (``relative=False``) each child takes one δ of the whole grid (the phone
        may sit differently now); every ``branch_every_m`` walked (``relative=True``) the children
        take the parent's δ plus ``branch_offsets_deg`` with a N(0, ``branch_sigma_deg``²) prior:
        piecewise-rigid tracks, so a compass that drifts or settles is followed.  A child inherits
        its parent's unary, wall history, pair rows and messages (the past is the parent's)."""
        pr = self.params
        if m.unit is not None:  # re-anchored hypotheses no longer follow their units' tracks
            self._drop_pairs(m.name)
            m.belief = None
            self._dirty = True
        h = m.hyps
        if relative:
            d_deg = np.asarray(pr.branch_offsets_deg, float)
            k_rel = np.asarray(pr.branch_scales, float)
            d_deg, k_rel = (a.reshape(-1) for a in np.meshgrid(d_deg, k_rel, indexing="ij"))
            log_prior = -0.5 * (d_deg / pr.branch_sigma_deg) ** 2 - 0.5 * (np.log(k_rel) / pr.branch_scale_sigma) ** 2
            jitter = np.zeros((len(d_deg), 2))
            j = self.floorplan.cell_m if pr.branch_jitter_m is None else pr.branch_jitter_m
            if j > 0:  # position children: the parent's δ and κ, moved by ±j east and north
                steps = np.array([[j, 0.0], [-j, 0.0], [0.0, j], [0.0, -j]])
                d_deg = np.r_[d_deg, np.zeros(4)]
                k_rel = np.r_[k_rel, np.ones(4)]
                log_prior = np.r_[log_prior, np.full(4, -0.5)]
                jitter = np.vstack([jitter, steps])
            rel = np.radians(d_deg)
        else:
            rel, k_rel, log_prior = self._deltas, np.ones(len(self._deltas)), self._log_prior
            jitter = np.zeros((len(rel), 2))
        K = len(rel)
        score = h.unary if m.belief is None else m.belief
        limit = pr.max_hypotheses * (1 if m.paired else 4)
        n_parents = limit // K if pr.merge_duplicates_m is None else int(limit * pr.branch_parents_factor) // K
        keep = self._cap(m, np.arange(len(score)), score, max(1, n_parents))
        h = h.take(keep)
        parent = np.repeat(np.arange(len(keep)), K)
        delta = np.tile(rel, len(keep)) + (h.delta[parent] if relative else 0.0)
        scale = np.tile(k_rel, len(keep)) * h.scale[parent]
        xy = h.xy[parent] + np.tile(jitter, (len(keep), 1))
        cell = self.floorplan.cell_index_at_xy(xy)
        ok = (cell >= 0) | ~np.tile(jitter.any(axis=1), len(keep))  # a child moved into a wall is dropped
        cell = np.where(cell >= 0, cell, h.cell[parent])
        prior = np.tile(log_prior, len(keep))
        parent, delta, scale, xy, cell, prior = parent[ok], delta[ok], scale[ok], xy[ok], cell[ok], prior[ok]
        unary = h.unary[parent] + prior
        belief = None if m.belief is None else m.belief[keep][parent] + prior
        if pr.merge_duplicates_m is not None:
            groups = duplicate_groups(xy, delta, scale, pr.merge_duplicates_m)
            rep, unary, belief = merge_duplicates(groups, unary, belief)
            if len(rep) > limit:  # the best `limit` by the member's score
                best = np.sort(np.argsort(-(unary if belief is None else belief), kind="stable")[:limit])
                rep, unary, belief = rep[best], unary[best], None if belief is None else belief[best]
            parent, delta, scale, xy, cell = parent[rep], delta[rep], scale[rep], xy[rep], cell[rep]
        m.hyps = _Hyps(anchor_xy=xy, anchor_p=np.tile(m.p, (len(parent), 1)), delta=delta, scale=scale,
                       unary=unary, xy=xy, cell=cell, hist=h.hist[parent], hist_xy=h.hist_xy[parent],
                       hist_lead=h.hist_lead[parent])
        self._reindex(m.name, keep[parent])
        m.belief = belief
        m.walked_at_branch_m = m.walked_m

    def beacon_round(self, t_s: float, pathloss_db: Mapping[str, Mapping[str, float]]) -> dict:
        """One round of beacons: add each pair's likelihood to its history matrix; BP now and then.

        Returns an empty dict (no per-round feasible sets: the evidence lives in the pair matrices)."""
        obs = []
        heard_by = {}
        for j, row in pathloss_db.items():
            for i, m_db in row.items():
                if i != j and i in self.members and j in self.members:
                    obs.append((j, i, float(m_db)))
                    heard_by.setdefault(i, set()).add(j)
        receivers = {j for j, row in pathloss_db.items() if any(i in self.members and i != j for i in row)}
        if self.params.max_pathloss_db is not None:
            senders = set(heard_by)
            for j in receivers:
                row = pathloss_db.get(j, {})
                for i in senders:
                    if i != j and i not in row:
                        thr = self.link_max_pathloss_db.get((j, i))
                        obs.append((j, i, None if thr is None else Unheard(thr)))
        for name, m in self.members.items():
            lead_xy = self._lead_xy(m)
            at_round = lead_xy is not None and self.params.beacons_at_round
            m.hyps.record_round(lead_xy, self._cells_of(lead_xy, m.hyps.cell) if at_round else None)
            if m.reps is not None:
                r = m.reps
                r.record_round(None, self._cells_of(r.at(m.p + m.lead), r.cell) if at_round else None)
            row = pathloss_db.get(name, {})
            m.heard = sum(1 for i in row if i in self.members and i != name)
            m.n_scans += m.heard > 0
        self.rounds.append((float(t_s), obs))
        self._heard_pairs.update(frozenset((j, i)) for (j, i, _) in obs)
        if self.params.together_radius_m is not None:
            from .rssmap import PathLossModel

            pl = PathLossModel()
            near_db = pl.pl0_db + pl.exponent_db * math.log10(self.params.together_radius_m)
            for key in {frozenset((j, i)) for (j, i, m_db) in obs if isinstance(m_db, float) and m_db <= near_db}:
                self._near_rounds[key] = self._near_rounds.get(key, 0) + 1
        r = len(self.rounds) - 1
        for (a, b), losses in _by_pair(obs, self.pair).items():
            self._loglik(self._pair_hist(a)[:, r], self._pair_hist(b)[:, r], *losses, radii=self._pair_radii(a, b),
                         out=self.pair[(a, b)])
        self._rounds_since_bp += 1
        self._dirty = self._dirty or bool(obs)
        touched = {n for ob in obs for n in ob[:2]}
        if self._rounds_since_bp >= self.params.bp_every_rounds:
            self._bp()
        self._clear_views()
        for name in touched:
            self._update_convergence(self.members[name])
        return {}

    def _pair_radii(self, a: str, b: str) -> tuple[int, int]:
        """``coarse_bound``: how many cells around each side's cells a beacon's path loss may come from
        (``k − 1`` for a member on units of k x k blocks, 0 for a member on its own hypotheses)."""
        if not self.params.coarse_bound:
            return (0, 0)
        r = lambda m: max(1, m.unit_k - 1) if m.unit is not None else 0  # noqa: E731
        return (r(self.members[a]), r(self.members[b]))

    def _loglik(self, ca: np.ndarray, cb: np.ndarray, *losses_db: float | None, radii: tuple[int, int] = (0, 0),
                out: np.ndarray | None = None) -> np.ndarray:
        """(H_a, H_b) log-likelihood of one or more beacons between a's and b's hypotheses (cells),
        float32: the sum over ``losses_db`` (a round's beacons each way of the pair; None: not heard).
        ``out``: an (H_a, H_b) float32 matrix (a pair matrix) the log-likelihood is added to, in place;
        it is returned (``out += _loglik(...)``, the same values).

        Fast path (:meth:`_quantise_pathloss`): the path loss is stored once quantised to
        ``LOSS_STEP_DB`` (a uint16 matrix over the cells) and the round's likelihood of the pair is
        tabulated over those levels, so a round costs two gathers per pair; :meth:`_loglik_reference`
        is the formula.  The gathers are taken a block of ``ca`` at a time (about 1 MB of the uint16
        matrix's rows): no (H_a, N) or (H_a, H_b) temporaries (20 MB and 13 MB for 1,800 units on
        building100) and 2x faster, the cache holding a block's rows.

        ``radii`` (r_a, r_b) > 0 (``coarse_bound``: a side on units): the path loss of a beacon is
        only known to lie in ``[lo, hi]``, the least and largest path loss between the cells within
        r_a cells of ``ca`` and r_b of ``cb`` (:meth:`_pathloss_bounds`), and the log-likelihood is its
        largest over the interval: a heard beacon ``m`` inside it costs ``log(ε + (1 − ε)) = 0``,
        below it the Gaussian at ``lo``, above it at ``hi``; a beacon not heard Φ at ``hi``.  Written
        as ``T_up[lo] + T_dn[hi]`` over the levels (at most one term of a heard beacon is not 0), it
        costs two gathers more."""
        if not self._quantise_pathloss():
            ll = sum(self._loglik_reference(ca, cb, m_db) for m_db in losses_db).astype(np.float32)
            return ll if out is None else np.add(out, ll, out=out)
        levels = self._levels_db
        bounds = self._pathloss_bounds(*radii) if max(radii) > 0 else None
        if bounds is not None:
            lo_m, hi_m = bounds
            t_up = np.zeros(levels.size)
            t_dn = np.zeros(levels.size)
            for m_db in losses_db:
                ll = self._loglik_of_loss(levels, m_db)
                if m_db is None or isinstance(m_db, Unheard):
                    t_dn += ll
                else:
                    t_up += np.where(levels > m_db, ll, 0.0)
                    t_dn += np.where(levels < m_db, ll, 0.0)
            a_side, b_side = (ca, cb) if radii[0] >= radii[1] else (cb, ca)  # lo1/hi1 blur their rows
            ia, ib = np.maximum(a_side, 0), np.maximum(b_side, 0)
            lo = np.take(np.take(lo_m, ia, axis=0), ib, axis=1)
            hi = np.take(np.take(hi_m, ia, axis=0), ib, axis=1)
            ll = (np.take(t_up.astype(np.float32), lo) + np.take(t_dn.astype(np.float32), hi))
            if radii[0] < radii[1]:
                ll = ll.T
            if (ca < 0).any() or (cb < 0).any():
                ll[(ca < 0)[:, None] | (cb < 0)[None, :]] = 0.0
            ll = np.ascontiguousarray(ll)
            return ll if out is None else np.add(out, ll, out=out)
        table = sum(self._loglik_of_loss(levels, m_db) for m_db in losses_db).astype(np.float32)
        res = np.empty((len(ca), len(cb)), np.float32) if out is None else out
        ia, ib = np.maximum(ca, 0), np.maximum(cb, 0)
        dead_a, dead_b = ca < 0, cb < 0  # rounds before a hypothesis existed (a later entry point)
        any_dead = dead_a.any() or dead_b.any()
        step = max(8, LOGLIK_BLOCK_BYTES // max(self._Lq.nbytes // max(len(self._Lq), 1), 1))
        for k in range(0, len(ca), step):
            rows = np.take(self._Lq, ia[k:k + step], axis=0)  # two 1-D gathers: about 2x faster than one 2-D
            ll = np.take(table, np.take(rows, ib, axis=1))
            if any_dead:
                ll[dead_a[k:k + step, None] | dead_b[None, :]] = 0.0
            if out is None:
                res[k:k + step] = ll
            else:
                res[k:k + step] += ll
        return res

    def _loglik_of_loss(self, L: np.ndarray, m_db: float | Unheard | None) -> np.ndarray:
        """log(ε + (1 − ε) λ(L)), λ the Gaussian of the heard beacon or Φ of the one not heard (None:
        censored at ``max_pathloss_db``; :class:`~clips_fusion.radio.Unheard`: at its link's threshold)."""
        pr = self.params
        if m_db is None or isinstance(m_db, Unheard):
            thr = pr.max_pathloss_db if m_db is None else m_db.max_pathloss_db
            like = ndtr((L - thr) / pr.sigma_db)
        else:
            like = np.exp(-0.5 * ((m_db - L) / pr.sigma_db) ** 2)
        return np.log(pr.outlier + (1.0 - pr.outlier) * like)

    def _loglik_reference(self, ca: np.ndarray, cb: np.ndarray, m_db: float | None) -> np.ndarray:
        """Plain reference of :meth:`_loglik`: the path loss looked up exactly, the formula applied."""
        if self.rssmap is None:
            raise ValueError("_loglik_reference needs the RSS map, which release_rssmap let go")
        ok = (ca >= 0)[:, None] & (cb >= 0)[None, :]
        L = self.rssmap.pathloss_db(np.maximum(ca, 0)[:, None], np.maximum(cb, 0)[None, :])
        return np.where(ok, self._loglik_of_loss(L, m_db), 0.0)

    # ------------------------------------------------------------------ pairing, pruning, BP

    def _after_change(self, member: str) -> None:
        self._clear_views()
        m = self.members[member]
        if not m.paired and len(m.hyps) <= self.params.max_hypotheses:
            if m.unit is not None:  # from its units to its own hypotheses: the rounds are replayed
                self._drop_pairs(member)
            m.paired = True
            self._pair_with_team(member)
            self._dirty = True

    @staticmethod
    def _in_pairs(m: _JMember) -> bool:
        return m.paired or m.unit is not None

    def _pair_hist(self, member: str) -> np.ndarray:
        """The cell at every round of the rows of ``member``'s pair matrices: its hypotheses, or its units' representatives."""
        m = self.members[member]
        return m.hyps.hist if m.unit is None else m.reps.hist

    def _pair_unary(self, m: _JMember) -> np.ndarray:
        """The unary over the rows of the pair matrices: per unit, the log-sum-exp of its hypotheses'."""
        if m.unit is None:
            return m.hyps.unary
        u = m.hyps.unary
        top = np.full(len(m.reps), -np.inf)
        np.maximum.at(top, m.unit, u)
        tot = np.bincount(m.unit, weights=np.exp(u - top[m.unit]), minlength=len(m.reps))
        with np.errstate(divide="ignore"):
            return top + np.log(tot)

    def _pair_with_team(self, member: str) -> None:
        """Build ``member``'s pair matrix with every other member in the pair factors (:meth:`_make_pair`)."""
        for other, o in self.members.items():
            if other != member and self._in_pairs(o):
                self._make_pair(member, other)

    def _make_pair(self, a: str, b: str) -> None:
        """Build ``M_ab`` by replaying every round so far."""
        ha, hb = self._pair_hist(a), self._pair_hist(b)
        M = np.zeros((len(ha), len(hb)), dtype=np.float32)
        radii = self._pair_radii(a, b)
        for r, (_, obs) in enumerate(self.rounds):
            losses = [m_db for (j, i, m_db) in obs if {i, j} == {a, b}]
            if losses:
                self._loglik(ha[:, r], hb[:, r], *losses, radii=radii, out=M)
        self.pair[(a, b)] = M

    def _prune(self, m: _JMember) -> None:
        belief = m.hyps.unary if m.belief is None else m.belief
        on_belief = self.params.prune_on_belief or (m.unit is not None and self.params.coarse_prune_on_belief)
        score = belief if on_belief else m.hyps.unary
        cut = self.params.prune_nats if m.unit is None or self.params.coarse_prune_nats is None else self.params.coarse_prune_nats
        keep = np.flatnonzero(score >= score.max() - cut)
        if m.paired and keep.size > self.params.max_hypotheses:
            keep = self._cap(m, keep, belief, self.params.max_hypotheses)
        if keep.size == len(score):
            return
        m.hyps = m.hyps.take(keep)
        if m.belief is not None:
            m.belief = m.belief[keep]
        if m.unit is None:
            self._reindex(m.name, keep)
            return
        alive, m.unit = np.unique(m.unit[keep], return_inverse=True)
        m.unit = m.unit.reshape(-1)
        if len(alive) < len(m.reps):  # units left without a hypothesis leave the pair matrices
            m.reps = m.reps.take(alive)
            self._reindex(m.name, alive)
        if self._coarse_refine() and len(m.hyps) > self.params.max_hypotheses:
            self._refine_units(m)

    def _coarse_refine(self) -> bool:
        """``coarse_refine``, or (None) whether the team has at least :data:`COARSE_REFINE_MIN_MEMBERS`."""
        on = self.params.coarse_refine
        return len(self.members) >= COARSE_REFINE_MIN_MEMBERS if on is None else bool(on)

    def _refine_units(self, m: _JMember) -> None:
        """``coarse_refine``: form ``m``'s units again on the finest start blocks that give at most
        ``max_hypotheses`` (block, δ) units over its hypotheses; each unit's representative is its
        hypothesis that starts nearest the block's central cell.  Its pair matrices are rebuilt."""
        fp = self.floorplan
        start = fp.cell_index_at_xy(m.hyps.anchor_xy)  # coarse hypotheses are anchored on cell centres
        if (start < 0).any():  # not a start lattice any more: nothing to refine
            return
        di = np.abs(m.hyps.delta[:, None] - self._deltas[None, :]).argmin(axis=1)
        K = len(self._deltas)
        for k in range(2, m.unit_k):  # k = 1 would be the hypotheses themselves
            if k not in self._blocks:
                self._blocks[k] = start_blocks(fp, k)
            block, centre = self._blocks[k]
            used, unit = np.unique(block[start] * K + di, return_inverse=True)
            if len(used) <= self.params.max_hypotheses:
                break
        else:
            return
        unit = unit.reshape(-1)
        d2 = ((fp.cell_xy_m[start] - fp.cell_xy_m[centre[block[start]]]) ** 2).sum(axis=1)
        order = np.lexsort((np.arange(len(unit)), d2, unit))  # by unit, then distance to the block's centre
        rep = order[np.r_[True, unit[order][1:] != unit[order][:-1]]]
        self._drop_pairs(m.name)
        m.unit, m.reps, m.unit_k = unit, m.hyps.take(rep), k
        self._pair_with_team(m.name)
        self._dirty = True

    def _cap(self, m: _JMember, keep: np.ndarray, belief: np.ndarray, cap: int) -> np.ndarray:
        """The ``cap`` of ``keep`` to keep (sorted): the best by belief, or :func:`diverse_top` over
        blocks of about ``cap_block_m`` when that option is on."""
        if self.params.cap_block_m is None:
            return np.sort(keep[np.argsort(-belief[keep], kind="stable")[:cap]])
        k = max(1, int(round(self.params.cap_block_m / self.floorplan.cell_m)))
        if self._cap_blocks is None or self._cap_blocks[0] != k:
            self._cap_blocks = (k, start_blocks(self.floorplan, k)[0])
        return keep[diverse_top(belief[keep], self._cap_blocks[1][m.hyps.cell[keep]], cap)]

    def _reindex(self, member: str, idx: np.ndarray) -> None:
        """Keep (or repeat) ``member``'s hypotheses ``idx`` in its pair matrices and incoming messages."""
        for key in list(self.pair):
            if key[0] == member:
                self.pair[key] = np.take(self.pair[key], idx, axis=0)  # np.take: ~2x faster than fancy indexing
            elif key[1] == member:
                self.pair[key] = np.take(self.pair[key], idx, axis=1)
        for key in list(self.msgs):
            if key[1] == member:
                self.msgs[key] = self.msgs[key][idx]

    def together_pairs(self, pairs) -> set:
        """The pairs of ``pairs`` that heard each other near (a path loss at most the open-space loss at
        ``together_radius_m``) in at least ``together_rounds`` rounds: their factor holds them together."""
        if self.params.together_radius_m is None:
            return set()
        k = self.params.together_rounds
        return {p for p in pairs if self._near_rounds.get(frozenset(p), 0) >= k}

    def _edge_weights(self, rho: float, pairs):
        """ρ per pair: ``rho``, and for a pair held together (:meth:`together_pairs`) at most
        2 / (1 + s), s the larger of the two members' numbers of such partners.

        Why (nineteenth session, benchmarks/bench_team_entry.py): a pair factor of two members that
        stand together is nearly an equality, and on a group of n members held together fractional BP's
        beliefs solve b = u + ρ (n − 1) b / 2 (every message carries its sender's belief but what it was
        sent): they count the group's evidence 1 / (1 − ρ (n − 1) / 2) times instead of n, which for
        ρ = 0.6 is 2.5 n at n = 4 and no fixed point at all from n = 5 (the audit's teams of five).  With
        ρ = 2 / n (the edge appearance probability of a spanning tree of the group) the count is exactly
        n, and with 2 / (1 + s) per edge the gain stays below 1 on any graph of such pairs."""
        near = self.together_pairs(pairs)
        if not near:
            return rho
        partners: dict[str, int] = {}
        for a, b in near:
            partners[a] = partners.get(a, 0) + 1
            partners[b] = partners.get(b, 0) + 1
        return {(a, b): (min(rho, 2.0 / (1 + max(partners[a], partners[b]))) if (a, b) in near else rho) for a, b in pairs}

    def _degree(self, member: str, names) -> int:
        """How many of ``names`` have exchanged a beacon (heard or missed) with ``member``."""
        return sum(1 for o in names if o != member and frozenset((member, o)) in self._heard_pairs)

    def _factor(self, a: str, b: str) -> np.ndarray:
        F = self.pair[(a, b)] if (a, b) in self.pair else self.pair[(b, a)].T
        return F if self.params.pair_weight == 1.0 else self.params.pair_weight * F

    def _bp(self) -> None:
        """Loopy BP over the paired members (:func:`team_bp`: log domain, damped, warm-started; ρ of
        ``bp_edge_weight``).

        Memory: BP keeps an exponentiated float32 copy of a pair matrix only while the matrices and
        the copies together stay within :data:`BP_PAIR_MIN_BYTES` or the most the matrices alone have
        held at a BP update (``pair_bytes_high``), whichever is larger; the other pairs are
        exponentiated block by block in every sweep (:func:`team_bp` ``max_exp_bytes``; the same
        messages to the bit).  So BP does not set the run's peak: on a building100 team of 12 the
        first updates hold 855 MB of pair matrices on coarse units, and keeping every copy doubled
        that; later, on the members' own hypotheses, 180-460 MB, and the copies fit.  The factors are
        let go before the pruning that follows, which replaces the pair matrices (:meth:`_reindex`,
        :meth:`_refine_units`): held until ``_bp`` returned, the old matrices stayed beside their
        replacements, 1.4 GB of pair matrices at once where 855 MB were in use (tracemalloc)."""
        self._rounds_since_bp = 0
        if not self._dirty:
            return
        self._dirty = False
        names = [n for n, m in self.members.items() if self._in_pairs(m)]
        pairs = [(a, b) for (a, b) in self.pair if a in names and b in names]
        cap = self.params.bp_max_weighted_degree
        rho = edge_weight(self.params.bp_edge_weight, len(names), cap,
                          max(self._degree(n, names) for n in names) if names and cap is not None else 0)
        self.bp_rho = rho
        unary = {n: self._pair_unary(self.members[n]) for n in names}
        factors = {(a, b): self._factor(a, b) for a, b in pairs}
        rho = self._edge_weights(rho, pairs)
        pair_bytes = sum(M.nbytes for M in factors.values())
        self.pair_bytes_high = max(self.pair_bytes_high, pair_bytes)
        msgs, into = team_bp(unary, factors, self.msgs, rho=rho, damping=self.params.bp_damping,
                             iterations=self.params.bp_iterations, tolerance_nats=self.params.bp_tolerance_nats,
                             max_exp_bytes=max(BP_PAIR_MIN_BYTES, self.pair_bytes_high) - pair_bytes)
        del factors  # the pruning below replaces the pair matrices (_reindex, _refine_units): the old ones go
        self.msgs.update(msgs)
        for n in names:
            m = self.members[n]
            m.belief = m.hyps.unary + (into[n] if m.unit is None else into[n][m.unit])
            self._prune(m)

    # ------------------------------------------------------------------ reading out

    def _weights(self, m: _JMember) -> np.ndarray:
        s = m.hyps.unary if m.belief is None else m.belief
        s = np.where(np.isfinite(s), s, -np.inf)
        top = s.max()
        if not np.isfinite(top):  # every hypothesis ruled out to machine precision: fall back to the walls
            s, top = m.hyps.unary, m.hyps.unary.max()
        w = np.exp(s - top)
        return w / w.sum()

    def _summary(self, m: _JMember):
        """(cells, cell weights, centre, spread, radius) of the member's position belief."""
        fp = self.floorplan
        w = self._weights(m)
        cw = np.bincount(m.hyps.cell, weights=w, minlength=fp.n_accessible)
        top = int(np.argmax(cw))
        # a hypothesis off the plan (walked through a wall) is reported at its last accessible cell
        on_plan = fp.cell_index_at_xy(m.hyps.xy) >= 0
        xy = np.where(on_plan[:, None], m.hyps.xy, fp.cell_xy_m[m.hyps.cell])
        d_top = np.hypot(*(xy - fp.cell_xy_m[top]).T)
        near = (d_top <= self.params.converge_radius_m) | (m.hyps.cell == top)
        centre = (w[near, None] * xy[near]).sum(axis=0) / w[near].sum()
        d = np.hypot(*(xy - centre).T)
        order = np.argsort(d)
        cum = np.cumsum(w[order])
        radius = float(d[order][min(np.searchsorted(cum, self.params.converge_mass), len(d) - 1)])
        spread = float(np.sqrt((w * d**2).sum()))
        order_c = np.argsort(-cw)
        cum_c = np.cumsum(cw[order_c])
        n_keep = int(min(np.searchsorted(cum_c, self.params.candidate_mass) + 1, np.count_nonzero(cw)))
        cells = np.sort(order_c[:n_keep])
        lead_xy = self._lead_xy(m)
        if lead_xy is not None:  # reported where the member is now, not at its last event
            centre = centre + (w[near, None] * (lead_xy[near] - m.hyps.xy[near])).sum(axis=0) / w[near].sum()
        return cells, cw[cells], (float(centre[0]), float(centre[1])), spread, radius

    def walked_since(self, member: str, dx_m: float, dy_m: float) -> None:
        """``member`` has walked ``(dx_m, dy_m)`` (its dead-reckoning frame, metres) since its last
        displacement event: less than a cell, so no event yet.

        Each hypothesis is then at ``x_h(P + lead) = s_h + κ_h R(δ_h)(P + lead − P(t_h))`` (the
        model of the module notes at the present time, not at the last event): the reported centre
        (:meth:`state`) and the smoothed track's positions at the next beacon rounds use it.  The
        evidence stays where it was: the walls on the events' segments, the beacons on the events'
        cells and the rigid-shift check on the events' positions, so the candidates, the convergence
        radius and the convergence are the same (``JointParams.beacons_at_round``: the beacons and
        the check at the round's positions instead).  Without it the estimate lags the walker by up
        to a cell (half a cell on average at the beacon rounds).  The next displacement event resets
        it to zero.
        """
        m = self._get(member)
        lead = np.array([dx_m, dy_m], float)
        if not np.isfinite(lead).all():
            raise ValueError(f"walked_since: (dx_m, dy_m) must be finite, got ({dx_m!r}, {dy_m!r})")
        if np.hypot(*lead) > MAX_LEAD_CELLS * self.floorplan.cell_m:
            raise ValueError(f"walked_since: {np.hypot(*lead):.1f} m since the last event is more than "
                             f"{MAX_LEAD_CELLS} cells: the path and the events are not in one frame")
        if not np.array_equal(lead, m.lead):
            m.lead = lead
            self._views.pop(member, None)
            self._summaries.pop(member, None)

    def _cells_of(self, xy: np.ndarray, fallback: np.ndarray) -> np.ndarray:
        """The accessible cell holding each point, ``fallback`` where it lies in a wall or off the plan."""
        c = self.floorplan.cell_index_at_xy(xy)
        return np.where(c >= 0, c, fallback)

    def _lead_xy(self, m: _JMember) -> np.ndarray | None:
        """(H, 2) the hypotheses at ``P + lead`` (None when the lead is zero)."""
        if not m.lead.any():
            return None
        return m.hyps.at(m.p + m.lead)

    def _clear_views(self) -> None:
        self._views.clear()
        self._summaries.clear()

    def _summary_of(self, m: _JMember):
        """:meth:`_summary`, computed once per member between events."""
        if m.name not in self._summaries:
            self._summaries[m.name] = self._summary(m)
        return self._summaries[m.name]

    def _update_convergence(self, m: _JMember) -> None:
        pr = self.params
        *_, centre, _, radius = self._summary_of(m)
        if m.latched:
            jumped = pr.release_on_jump and jumped_from_fix(m.fix_xy, m.fix_walked_m, centre, m.walked_m,
                                                            pr.release_radius_m + self.floorplan.cell_m)
            m.wide = m.wide + 1 if radius > pr.release_radius_m else 0
            if m.wide >= pr.release_hold or jumped:
                m.latched, m.hold, m.wide, m.fix_xy = False, 0, 0, None
            else:
                m.fix_xy, m.fix_walked_m = centre, m.walked_m
            return
        m.hold = m.hold + 1 if radius <= pr.converge_radius_m else 0
        if m.hold >= pr.converge_hold:
            if pr.shift_check:
                if m.shift_failed_at_m is not None and m.walked_m < m.shift_failed_at_m + pr.shift_recheck_m:
                    return
                check = self.placement_check(m.name)
                self.shift_checks.append((m.name, m.walked_m, check.mass, check.best_other_m, check.margin_nats))
                if check.mass < pr.shift_mass:
                    m.shift_failed_at_m = m.walked_m
                    return
            m.latched = True
            m.fix_xy, m.fix_walked_m = centre, m.walked_m
            if m.distance_at_convergence_m is None:
                m.distance_at_convergence_m = m.walked_m

    def placement_check(self, member: str):
        """:func:`clips_fusion.ambiguity.rigid_shift_mass` for the team as it stands: the most
        probable track of every member in the pair factors on its own hypotheses (``member`` always)."""
        from .ambiguity import rigid_shift_mass

        tracks = {}
        for n, o in self.members.items():
            if n == member or (self._in_pairs(o) and o.unit is None):
                best = int(np.argmax(self._weights(o)))
                tracks[n] = o.hyps.hist_xy[best].astype(float)
                if self.params.beacons_at_round:  # where the beacons were scored
                    tracks[n] = tracks[n] + o.hyps.hist_lead[best]
        anchored = any(self.members[n].anchored for n in tracks)
        return rigid_shift_mass(self.floorplan, tracks, [obs for _, obs in self.rounds], self._loglik_pairs,
                                log_wall=self._log_wall, radius_m=self.params.converge_radius_m,
                                max_shift_m=self.params.shift_max_m, prior_sigma_m=self.floorplan.cell_m if anchored else None,
                                absolute_walls=self.params.shift_absolute_walls is not None,
                                absolute_min_off_share=self.params.shift_absolute_walls or 0.0)

    def _loglik_pairs(self, ca: np.ndarray, cb: np.ndarray, m_db: float | None) -> np.ndarray:
        """(n,) log-likelihood of one beacon for the cell pairs (ca[k], cb[k]) (cf. :meth:`_loglik`)."""
        if not self._quantise_pathloss():
            return self._loglik_of_loss(np.asarray(self.rssmap.pathloss_db(ca, cb), float), m_db)
        return self._loglik_of_loss(self._levels_db, m_db)[self._Lq[ca, cb]]

    def _pathloss_bounds(self, r_a: int, r_b: int) -> tuple[np.ndarray, np.ndarray] | None:
        """``coarse_bound``: (lo, hi), (N, N) uint16 levels of the least and largest quantised path
        loss between the accessible cells within Chebyshev distance ``r = max(r_a, r_b)`` of the row's
        cell and within ``min(r_a, r_b)`` of the column's (a cell whose neighbour is not accessible
        stands in for it).  The path loss is symmetric, so a pair with the larger radius on its second
        side reads them transposed.  Built once per radius pair (about 4 N² bytes)."""
        key = (max(r_a, r_b), min(r_a, r_b))
        if key not in self._Lq_bounds:
            n = int(self._Lq.shape[0])
            have = physical_memory_bytes()
            used = sum(a.nbytes + b.nbytes for v in self._Lq_bounds.values() if v is not None for a, b in [v])
            if used + 4 * n * n > LQ_MAX_BYTES or (have is not None and used + 4 * n * n > have / 5):
                self._Lq_bounds[key] = None  # too large: the representatives' cells (coarse_bound off)
                return None
            fp = self.floorplan
            rc = fp.accessible_rc
            grid = fp.index_grid
            own = np.arange(fp.n_accessible)

            def neighbours(r):
                out = []
                for dr in range(-r, r + 1):
                    for dc in range(-r, r + 1):
                        rr, cc = rc[:, 0] + dr, rc[:, 1] + dc
                        inside = (rr >= 0) & (rr < grid.shape[0]) & (cc >= 0) & (cc < grid.shape[1])
                        nb = np.full(len(own), -1, np.int64)
                        nb[inside] = grid[rr[inside], cc[inside]]
                        out.append(np.where(nb >= 0, nb, own))
                return out

            Lq = self._Lq
            lo = Lq.copy()
            hi = Lq.copy()
            for nb in neighbours(key[0]):
                np.minimum(lo, np.take(Lq, nb, axis=0), out=lo)
                np.maximum(hi, np.take(Lq, nb, axis=0), out=hi)
            if key[1]:
                lo0, hi0 = lo.copy(), hi.copy()
                for nb in neighbours(key[1]):
                    np.minimum(lo, np.take(lo0, nb, axis=1), out=lo)
                    np.maximum(hi, np.take(hi0, nb, axis=1), out=hi)
            self._Lq_bounds[key] = (lo, hi)
        return self._Lq_bounds[key]

    def _quantise_pathloss(self) -> bool:
        """Build, on first use, the path loss between every two cells quantised to ``LOSS_STEP_DB``
        as an (N, N) uint16 matrix (2 N² bytes: 128 MB at 8,000 cells), if it fits in
        :data:`LQ_MAX_BYTES` and a fifth of this computer's memory; True when it is there.
        A map of the project's :class:`clips_fusion.rssmap.RssMap` is read one column at a time
        (no float64 N x N copy); other maps through ``matrix()`` up to 6,000 cells."""
        if self._Lq is not None or self._lq_tried:
            return self._Lq is not None
        self._lq_tried = True
        n = int(self.rssmap.n)
        have = physical_memory_bytes()
        if 2 * n * n > LQ_MAX_BYTES or (have is not None and 2 * n * n > have / 5):
            return False
        if all(hasattr(self.rssmap, a) for a in ("column", "sorted_db", "diag_db")):
            sd = np.asarray(self.rssmap.sorted_db)
            L0 = float(min(sd.min() if sd.size else np.inf, np.min(self.rssmap.diag_db)))
            Lq = np.empty((n, n), dtype=np.uint16)
            for v in range(n):
                q = np.rint((self.rssmap.column(v) - L0) / LOSS_STEP_DB)
                if q.max(initial=0) >= 65535:
                    return False
                Lq[:, v] = q
        elif n <= 6000:
            L = np.asarray(self.rssmap.matrix(), dtype=np.float64)
            L0 = float(L.min())
            q = np.rint((L - L0) / LOSS_STEP_DB)
            if q.max() >= 65535:
                return False
            Lq = q.astype(np.uint16)
        else:
            return False
        self._Lq, self._L0 = Lq, L0
        self._levels_db = L0 + LOSS_STEP_DB * np.arange(int(Lq.max()) + 1)
        return True

    def release_rssmap(self) -> bool:
        """Quantise the path loss now (:meth:`_quantise_pathloss`) and, if that matrix was built, let
        the RSS map go (``rssmap`` becomes None); True when it did.

        With the quantised matrix every beacon is scored from it (rounds, replays, the rigid-shift
        check, ``coarse_bound``), so the map is no longer read, and the engine's results are the same
        (it is built from the same map, only sooner); :meth:`_loglik_reference` (the formula, for the
        tests) needs the map.  Why: ``clips locate`` lets its map go for the team run when nothing
        after needs it, and the map (208 MB on building100, 5,655 cells: sorted values and ranks)
        stood beside the pair matrices at the run's peak."""
        if self.rssmap is None or not self._quantise_pathloss():
            return False
        self.rssmap = None
        return True

    def state(self, member: str) -> MemberState:
        """The current :class:`clips_fusion.team.MemberState` of ``member``."""
        m = self._get(member)
        if member in self._views:
            return self._views[member]
        cells, w, centre, spread, radius = self._summary_of(m)
        cells, w = cells.copy(), w.copy()
        cells.setflags(write=False)
        w.setflags(write=False)
        tight = spread <= 4.0 or m.latched
        view = MemberState(
            name=member, t_s=m.t_last_s, candidates=cells, weights=w, n_candidates=int(cells.size), converged=m.latched,
            centre_xy_m=centre, spread_m=spread if not m.latched else min(spread, radius), n_components=1 if tight else 2,
            distance_walked_m=m.walked_m, distance_at_convergence_m=m.distance_at_convergence_m,
            anchor=None, heard=m.heard, matched=m.heard, n_reseeds=0, n_scans=m.n_scans, radius_m=radius)
        self._views[member] = view
        return view

    def snapshot(self) -> dict[str, MemberState]:
        return {n: self.state(n) for n in self.members}

    def smoothed_track(self, member: str) -> SmoothedTrack:
        """Where ``member`` was at every beacon round so far, given everything up to now
        (:func:`ancestral_mean` of its hypotheses' pasts under its current belief): offline, the
        whole mission's evidence places the start of a walk too, long before the member converged."""
        m = self._get(member)
        # where the lineages were at each round's own time: at their event, plus the part of a cell since
        xy, spread = ancestral_mean(m.hyps.hist_xy + m.hyps.hist_lead, self._weights(m))
        t = np.array([r[0] for r in self.rounds], dtype=float)
        return SmoothedTrack(member, t, xy, spread)
