"""Every number a figure's caption states is shown by the figure (issue 19, item 5)."""

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from vfilc.book.checks import caption_number_problems, caption_numbers, figure  # noqa: E402
from vfilc.core.config import ConfigError  # noqa: E402


@pytest.fixture
def fig():
    f, ax = plt.subplots()
    yield f, ax
    plt.close(f)


def _missing(f, caption):
    return [p.split(" is not")[0] for p in caption_number_problems(f, caption)]


def test_caption_numbers_leave_out_references_and_names():
    cap = (
        "The j7 of wiping_h10cm_f0.80_r0 on the CRANE-X7 with water25ml, by equation 1 and "
        "Eq. (2): 0.6 Hz, 81 % and ±5 %, 2 trials. Cf. the paper's Fig. 12 and the paper's "
        "Figs. 10 and 11."
    )
    assert caption_numbers(cap) == [("0.6", False), ("81", True), ("5", True), ("2", False)]
    # a figure number outside a reference to the paper's figures is a number like any other
    assert caption_numbers("Fig. 3 of 4 panels") == [("3", False), ("4", False)]
    # the dash of a range is not a sign, and the end of a sentence not a decimal point
    assert caption_numbers("from 0.88-0.93. Then 12.") == [
        ("0.88", False),
        ("0.93", False),
        ("12", False),
    ]
    with pytest.raises(ConfigError, match="caption must be a string"):
        caption_numbers(None)


def test_numbers_the_figure_draws_pass_and_others_are_named(fig):
    f, ax = fig
    ax.plot([0.0, 1.0, 2.0], [0.1297, 0.5, 1.43])
    ax.set_xlim(-0.1, 2.1)
    assert _missing(f, "0.13 and 1.43, no counterpart in the paper") == []
    assert _missing(f, "1.4 and 0.5") == []  # 1.43 printed with one decimal is 1.4
    assert _missing(f, "0.12 and 1.44 and 7") == ["0.12", "1.44", "7"]
    # each missing number once, in the caption's order, with its percent sign
    assert _missing(f, "7.5 %, 3.3 and 7.5 %") == ["7.5 %", "3.3"]


def test_percent_matches_the_fraction_or_the_percentage(fig):
    f, ax = fig
    ax.bar([0, 1], [0.81, 12.0])
    assert _missing(f, "81 % and 12 %") == []  # 0.81 drawn, and 12 itself
    assert _missing(f, "82 %") == ["82 %"]
    # without a percent sign, 81 is not the fraction 0.81
    assert _missing(f, "81") == ["81"]


def test_written_numbers_count_with_at_least_the_captions_decimals(fig):
    f, ax = fig
    ax.set_axis_off()  # no ticks, no limits: only what is written
    ax.set_title("n = 5, f = 0.61Hz, 1.5 s, h7cm")
    ax.legend(handles=[plt.Line2D([], [], label="21%")])
    assert _missing(f, "5 trials, 0.61 Hz and 0.6 Hz, 21 %") == []
    # "1.5" does not state 1.50, nor "h7cm" a 7
    assert _missing(f, "1.50 and 7") == ["1.50", "7"]


def test_text_artists_of_every_kind_are_read(fig):
    f, ax = fig
    ax.set_axis_off()
    ax.annotate("33", (0.5, 0.5))
    ax.set_xlabel("44 (hidden with the axis)")
    f.suptitle("55")
    f.supxlabel("66")
    f.text(0.1, 0.1, "77")
    assert _missing(f, "33 55 66 77 44") == ["44"]  # an invisible axis shows nothing


def test_ticks_limits_and_collections(fig):
    f, ax = fig
    ax.scatter([3.25], [4.75])
    ax.errorbar([10.0], [20.0], yerr=[[1.5], [2.5]])
    ax.fill_between([0.0, 1.0], [0.2, 0.2], [0.9, 0.9])
    ax.axhspan(2.0, 15.0, alpha=0.1)
    ax.axhline(9.125)  # its y is data, its x the axes' 0 to 1
    ax.set_xlim(-1.0, 12.0)
    ax.set_ylim(0.0, 30.0)
    assert _missing(f, "3.25 4.75 18.5 22.5 0.2 0.9 2 15 9.125 -1.0 30.0") == []
    # a scatter's marker path, the axes' background patch and a legend's handles are not data
    ax.legend(handles=[plt.Line2D([0.37], [0.37], label="x")])
    assert _missing(f, "0.37 4.76") == ["0.37", "4.76"]


def test_images_contours_and_meshes(fig):
    f, ax = fig
    ax.imshow(np.array([[0.25, 0.5], [0.75, 3.5]]))
    g, (a2, a3) = plt.subplots(1, 2)
    try:
        x, y = np.meshgrid(np.linspace(0, 1, 5), np.linspace(0, 1, 5))
        a2.contour(x, y, x + y, levels=[0.35, 1.65])
        a3.pcolormesh(x, y, 7.5 + x * y)
        assert _missing(g, "0.35 1.65 7.5 8.5 1.66") == ["1.66"]
    finally:
        plt.close(g)
    assert _missing(f, "0.25 and 3.5, 3.6") == ["3.6"]


def test_figure_refuses_a_caption_with_a_number_its_figure_does_not_show(fig):
    f, ax = fig
    ax.plot([0, 1], [0.4, 0.6])
    with pytest.raises(ConfigError, match=r"'a-fig'.*2\.5 is not shown.*7 is not shown"):
        figure(f, "a-fig", "At 0.6 Hz, 2.5 and 7 trials. Cf. the paper's Fig. 10.")
    # a paper reference needs no drawn counterpart, and the check runs after the caption's own
    with pytest.raises(ConfigError, match="must name the paper's figure"):
        figure(f, "a-fig", "At 9 Hz.")
    figure(f, "a-fig", "At 0.6 Hz. Cf. the paper's Figs. 10 and 11.")  # glued and closed
    assert not plt.fignum_exists(f.number)
