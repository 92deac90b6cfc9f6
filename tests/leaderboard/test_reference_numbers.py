"""The reference policies' leaderboard episodes, pinned: each cell of the default benchmark's
reduced backend (seeds 0-2, run as the leaderboard runs them, :func:`leaderboard.cells.run_cell`)
gives the RMSE (N) and return it gave when ``LEADERBOARD.md`` was generated, and these agree
with the table's published cells.

Issue 29, item 10: a one-line change to the motion-compensating reference raised its RMSE on
``cardiac`` by 55 % while every other test passed. Here any change to a number that reaches
the leaderboard (the tissue, the reward, the estimators, the policies, the motion filter)
fails, naming the cell. If a change is meant to move the leaderboard, regenerate it and these
numbers together (``softcontact-bench --config default``; the comment in PINNED says how).
"""

import re
from pathlib import Path

import numpy as np
import pytest

from leaderboard.cells import run_cell
from leaderboard.score import episode_scores
from leaderboard.suite import load_benchmark

ROOT = Path(__file__).resolve().parents[2]
SEEDS = (0, 1, 2)
#: relative tolerance of the pinned figures: far below any change of the method (the
#: leaderboard itself holds bit for bit), above a platform's last-digit differences
REL = 1e-9

# (policy, scenario): ((RMSE in N, return) per seed 0, 1, 2); from run_cell on the default
# benchmark's reduced tasks (the loop in _cell_tasks), printed with repr
PINNED = {
    ("fixed", "static_cubes"): (
        (1.1845977430718824, -49.904653516800956),
        (1.1845050921995441, -49.89825216153432),
        (1.1846063300014735, -49.90103033617889),
    ),
    ("fixed", "pulsating_membrane"): (
        (1.850374884050007, -92.98260607995523),
        (1.8503711535170233, -92.98622877898929),
        (1.8503268250022766, -92.97690469277703),
    ),
    ("fixed", "cardiac"): (
        (1.0373141976667828, -51.15083909356963),
        (1.0372963371488026, -51.151427670730556),
        (1.0371771406771226, -51.13878745518122),
    ),
    ("clairvoyant", "static_cubes"): (
        (0.2734942861582391, -12.545408573462161),
        (0.2735057471799427, -12.545667087479863),
        (0.27349786584876445, -12.545513965573349),
    ),
    ("clairvoyant", "pulsating_membrane"): (
        (0.033063558438415436, -14.634382753257158),
        (0.0330597691519122, -14.634374545010717),
        (0.033062552105139455, -14.634380170919776),
    ),
    ("clairvoyant", "cardiac"): (
        (0.03081733832842716, -15.232405974440088),
        (0.030817354809879974, -15.232402968002068),
        (0.03081689807281473, -15.232405283049346),
    ),
    ("adaptive_rls", "static_cubes"): (
        (1.110421735697051, -42.04841042883985),
        (1.0916587212700488, -40.807956461850594),
        (1.0962483857111154, -40.94745593913166),
    ),
    ("adaptive_rls", "pulsating_membrane"): (
        (1.461996214658574, -72.49096304281244),
        (1.478433416235152, -71.64056711257633),
        (1.4735025374497732, -73.66961232868766),
    ),
    ("adaptive_rls", "cardiac"): (
        (1.0548402545641415, -52.53172354610757),
        (1.0454276810612608, -51.8895733636381),
        (1.053283211146071, -52.39165197099755),
    ),
    ("adaptive_rls_exp", "static_cubes"): (
        (1.1180789735489696, -42.2148614124158),
        (1.1081529285139529, -41.63737240881869),
        (1.099740638437328, -41.10004066960263),
    ),
    ("adaptive_rls_exp", "pulsating_membrane"): (
        (1.40687078639042, -68.58988215025688),
        (1.503980378948699, -72.34961998021294),
        (1.509971407946214, -72.48222812933824),
    ),
    ("adaptive_rls_exp", "cardiac"): (
        (1.0542736716025785, -52.47491697134497),
        (1.0465559362480557, -51.900815707675534),
        (1.051929659308377, -52.26992305478625),
    ),
    ("adaptive_kf", "static_cubes"): (
        (1.1369761847221287, -43.443076293117),
        (1.077019865265204, -40.001315088941226),
        (1.1035758022795428, -41.379938419719444),
    ),
    ("adaptive_kf", "pulsating_membrane"): (
        (1.547824361786547, -78.57139416287478),
        (1.628998493227865, -85.0816505713505),
        (1.6436927034222726, -86.49776615226901),
    ),
    ("adaptive_kf", "cardiac"): (
        (1.034821238891764, -51.69531487235305),
        (1.0535604919263737, -52.56449122707042),
        (1.0440384799828055, -51.76583948895968),
    ),
    ("adaptive_lockin", "static_cubes"): (
        (1.1006228427713391, -41.31603159649271),
        (1.103092856394101, -41.52691204118436),
        (1.0841090008751988, -40.28208789853532),
    ),
    ("adaptive_lockin", "pulsating_membrane"): (
        (1.4339821014552419, -66.42262254388459),
        (1.4777848888702516, -72.34142691832221),
        (1.4621463985984686, -70.16691690561427),
    ),
    ("adaptive_lockin", "cardiac"): (
        (1.0534065717640677, -51.97025044452114),
        (1.052418997273542, -52.03122377648246),
        (1.0526134860529306, -51.91218980778872),
    ),
    ("adaptive_rls_ff", "static_cubes"): (
        (1.2210742784182698, -51.87090047971097),
        (1.177169616173018, -50.08181373226959),
        (1.2298204197332117, -52.55261538479911),
    ),
    ("adaptive_rls_ff", "pulsating_membrane"): (
        (1.0068044299754555, -43.1911182128151),
        (1.0188116649326853, -46.17944299095798),
        (1.1836365324927312, -56.1666601785868),
    ),
    ("adaptive_rls_ff", "cardiac"): (
        (0.5205122394777554, -24.06814914649119),
        (0.48735605982974134, -23.163447805269996),
        (0.5170758469043579, -24.133038821168174),
    ),
    ("predictive_ff", "static_cubes"): (
        (1.208694829579785, -54.59149531509607),
        (1.183737453696901, -51.16506927661188),
        (1.2952865747775864, -61.92525840739253),
    ),
    ("predictive_ff", "pulsating_membrane"): (
        (0.884398291476918, -37.75602793291339),
        (0.8085737168405308, -31.247199228736115),
        (0.8350455769008819, -34.660718676595906),
    ),
    ("predictive_ff", "cardiac"): (
        (0.38565781275273714, -20.233087092623453),
        (0.3821450192336581, -20.032959061094644),
        (0.3780889994588248, -19.983125655172593),
    ),
    ("predictive_ff_lockin", "static_cubes"): (
        (1.4937589170566936, -71.25882557949716),
        (1.2335424932210695, -55.44244712860315),
        (1.4909388669921635, -77.29495939698901),
    ),
    ("predictive_ff_lockin", "pulsating_membrane"): (
        (0.9152355611408763, -36.85414414216907),
        (0.8502803443510969, -36.592987412746595),
        (0.8693403334984697, -37.112025271478274),
    ),
    ("predictive_ff_lockin", "cardiac"): (
        (0.3584425468878558, -19.39969170426862),
        (0.3569634120058216, -19.48377987934702),
        (0.36253458876926664, -19.517258135215748),
    ),
}


def _cell_tasks(policy: str, scenario: str):
    tasks = load_benchmark("default").tasks(ROOT / "no-agents")
    return [
        t
        for t in tasks
        if t.backend == "reduced"
        and t.policy == policy
        and t.reported_scenario == scenario
        and t.seed in SEEDS
    ]


@pytest.mark.parametrize(("policy", "scenario"), list(PINNED), ids="-".join)
def test_reference_cell_gives_the_leaderboards_rmse_and_return(policy, scenario):
    rows = run_cell(_cell_tasks(policy, scenario))
    assert [r["seed"] for r in rows] == list(SEEDS)
    got = [(r["rmse_n"], r["return"]) for r in rows]
    np.testing.assert_allclose(got, PINNED[policy, scenario], rtol=REL, atol=0)
    assert not any(r["unsafe"] for r in rows)


def _published_reduced_cells() -> dict[tuple[str, str], tuple[float, float]]:
    """LEADERBOARD.md's reduced table: (policy, scenario) -> (mean RMSE, its spread) in N."""
    text = (ROOT / "LEADERBOARD.md").read_text(encoding="utf-8")
    section = text.split("## Backend `reduced`", 1)[1].split("## ", 1)[0]
    lines = [ln for ln in section.splitlines() if ln.startswith("|")]
    head = [c.strip() for c in lines[0].strip("|").split("|")]
    out = {}
    for ln in lines[2:]:
        cells = [c.strip() for c in ln.strip("|").split("|")]
        if len(cells) != len(head):
            continue
        policy = cells[head.index("policy")].strip("`")
        for scenario in ("static_cubes", "pulsating_membrane", "cardiac"):
            m = re.fullmatch(r"([0-9.]+) ± ([0-9.]+)", cells[head.index(scenario)])
            if m:
                out[policy, scenario] = (float(m[1]), float(m[2]))
    return out


def test_the_pinned_numbers_are_the_published_leaderboards():
    # the table's cells are means over 10 seeds (2 decimals) and their spread; 3 of those
    # seeds lie within twice the spread of the mean, plus the rounding
    published = _published_reduced_cells()
    for (policy, scenario), rows in PINNED.items():
        mean, spread = published[policy, scenario]
        got = np.mean([rmse for rmse, _ in rows])
        assert abs(got - mean) <= 2 * spread + 0.01, (policy, scenario, got, mean, spread)


def test_the_scores_of_the_pinned_cells_follow_the_documented_formula():
    # 100 (RMSE_fixed - RMSE) / (RMSE_fixed - RMSE_clairvoyant): 0 for fixed, 100 for
    # clairvoyant, predictive_ff's cardiac episodes about 65 (the leaderboard's best
    # reference on its best scenario)
    rows = [
        {"policy": p, "scenario": s, "backend": "reduced", "seed": k, "rmse_n": rows[k][0]}
        for (p, s), rows in PINNED.items()
        for k in SEEDS
    ]
    keys = [(r["policy"], r["scenario"], r["seed"]) for r in rows]
    scores = dict(zip(keys, episode_scores(rows), strict=True))
    for s in ("static_cubes", "pulsating_membrane", "cardiac"):
        for k in SEEDS:
            assert scores["fixed", s, k] == 0.0
            assert scores["clairvoyant", s, k] == pytest.approx(100.0, rel=1e-12)
    cardiac = [scores["predictive_ff", "cardiac", k] for k in SEEDS]
    assert cardiac == pytest.approx([64.7450, 65.0934, 65.4923], abs=1e-4)
