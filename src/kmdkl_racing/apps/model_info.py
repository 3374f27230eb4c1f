"""`kmdkl-racing model-info`: print a model's card (what it was trained on, its parent, the code
that trained it, its settings and metrics; `prediction.cards`).

    kmdkl-racing model-info config/models/kmdkl
    kmdkl-racing model-info models/kmdkl_heat1 --json
"""
from ..prediction.cards import card_json, card_lines
from ..prediction.storage import read_metadata


def add_arguments(parser) -> None:
    parser.add_argument("model_dir", metavar="DIR", help="model directory (model.json, model.pt)")
    parser.add_argument("--json", action="store_true", help="the card's fields as JSON instead of lines")


def run(args) -> int:
    metadata = read_metadata(args.model_dir)
    print(card_json(metadata) if args.json else "\n".join(card_lines(metadata, args.model_dir)))
    return 0
