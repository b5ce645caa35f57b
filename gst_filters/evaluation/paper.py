"""The seed paper's Table 1 and the dataset style types that stand for its
garments (the rows set beside ours in ``table.md`` and the report)."""

from __future__ import annotations

__all__ = ["PAPER_TABLE1", "paper_garment"]

#: the seed paper's Table 1 (standard body -> apple body)
PAPER_TABLE1 = (
    {
        "garment": "mid-sleeve dress",
        "key": "dress",
        "vertices": 18352,
        "faces": 36475,
        "body_faces": 37744,
        "r_ab": 0.0440,
        "r_ab_redraped": 0.0700,
    },
    {
        "garment": "short-sleeve T-shirt",
        "key": "tshirt",
        "vertices": 11413,
        "faces": 22866,
        "body_faces": 37744,
        "r_ab": 0.0974,
        "r_ab_redraped": 0.2619,
    },
    {
        "garment": "short-sleeve gown",
        "key": "gown",
        "vertices": 78169,
        "faces": 156054,
        "body_faces": 37744,
        "r_ab": 0.0606,
        "r_ab_redraped": 0.2107,
    },
)


def paper_garment(style_type) -> dict | None:
    """The row of :data:`PAPER_TABLE1` a dataset style type stands for
    (``tshirt`` / ``t_shirt``..., ``dress``, ``gown``), or None.  The pattern
    library's ``dress`` type is the paper's mid-sleeve dress."""
    t = str(style_type or "").lower().replace("-", "_")
    if "gown" in t:
        key = "gown"
    elif "tshirt" in t or "t_shirt" in t:
        key = "tshirt"
    elif "dress" in t:
        key = "dress"
    else:
        return None
    return next(dict(p) for p in PAPER_TABLE1 if p["key"] == key)
