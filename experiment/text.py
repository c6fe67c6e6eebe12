"""Text screens in English and Japanese, rendered with Pillow into RGBA images for textures."""
from __future__ import annotations

import shutil
import subprocess
from functools import lru_cache
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from core.commands import CommandError

STRINGS = {
    "en": {
        "instructions": "First one person walks alone. Remember how they walk.\n"
                        "Then {figures} people walk. Click the one who is the same person,\n"
                        "as fast and as accurately as you can.{rule}\n\nPress SPACE to start.",
        "instructions_until_correct": "\nIf you click someone else, keep looking until you find them.",
        "instructions_single": "\nYou have one click in each trial.",
        "instructions_mark_seen": "\nIf you click someone else, a blue box flashes there:\nkeep looking until "
                                  "you find them.",
        "instructions_mark_wrong": "\nIf you click someone else, it is marked \"Not this one\":\nkeep looking until "
                                   "you find them.",
        "resumed": "The session goes on where it stopped.\nEverything so far is saved.\n\nPress SPACE to continue.",
        "practice_done": "Practice is over. The real trials start now.\n\nPress SPACE to continue.",
        "break": "Take a short break.\n\nPress SPACE to continue.",
        "end": "Thank you! The session is complete.",
        "confirm_quit": "Quit the session?\nEverything so far is saved.\n\nY: quit    N: continue",
        "wrong": "Not this one",
        "right": "Correct",
        "reveal": "This was the person",
        "calibrate": "Hold a credit card (or any card of that size) against the screen.\n"
                     "Use the arrow keys until the box is as wide as the card, then press SPACE.",
        "slow_display": "This display refreshes too slowly for the walking figures; please use another screen.",
        "too_small": "The window is too small for the figures at their size; please enlarge it (or go full screen) "
                     "and reload.",
        "download": "Thank you! The session is complete.\nDownload your results with the link below and send the file "
                    "to the experimenter.\nThen you can close this page.",
        "download_link": "Download the results",
        "sent": "Thank you! The session is complete and your results have been sent.\nYou can close this page.",
        "stopped_download": "The session was stopped. Everything up to then is saved.\nDownload your results with the "
                            "link below and send the file to the experimenter.\nThen you can close this page.",
        "stopped_sent": "The session was stopped. Everything up to then is saved and has been sent.\nYou can close "
                        "this page.",
        "loading": "Loading the experiment: {percent} %",
        "length": "This study takes about {minutes} minutes: {trials} short trials of finding a walker.",
        "link_incomplete": "This link is not complete. Please open the study again from the page where you found it.",
        "study_full": "Sorry, this study has no places left. Please return it where you found it.",
        "preview": "This is a preview. Accept the task first, then the study starts.",
        "code": "Your completion code: {code}",
        "code_aborted": "Your code for a stopped session (not a completion code): {code}",
        "code_screened_out": "Your code for a session this display could not run (not a completion code): {code}",
        "sending_back": "You are now taken back to where you came from.",
        "return_link": "Then go back to where you came from",
        "broken": "The study cannot run here: something went wrong. Please tell the experimenter "
                  "(the details are in the browser's console).",
        "display_restore": "The window changed: its size, its zoom or full screen, or it was hidden.\n"
                           "Please put it back as it was (the same zoom, large enough) and keep it in front.",
        "display_fullscreen": "The page left full screen.\n\nPress SPACE to return to full screen.",
        "display_back": "The window is back. This trial starts again.\n\nPress SPACE to continue.",
    },
    "ja": {
        "instructions": "最初に一人が歩きます。その歩き方を覚えてください。\n"
                        "次に{figures}人が歩きます。同じ人をできるだけ速く正確にクリックしてください。{rule}\n\n"
                        "スペースキーで開始します。",
        "instructions_until_correct": "\n違う人をクリックしたら、見つかるまで探し続けてください。",
        "instructions_single": "\nクリックは一回の試行につき一回です。",
        "instructions_mark_seen": "\n違う人をクリックするとそこに青い枠が一瞬表示されます。\n"
                                  "見つかるまで探し続けてください。",
        "instructions_mark_wrong": "\n違う人をクリックすると「違います」と表示されます。\n"
                                   "見つかるまで探し続けてください。",
        "resumed": "中断したところから続けます。\nここまでの記録は保存されています。\n\nスペースキーで続けます。",
        "practice_done": "練習は終わりです。これから本番です。\n\nスペースキーで続けます。",
        "break": "少し休憩してください。\n\nスペースキーで続けます。",
        "end": "ありがとうございました。セッションは終了です。",
        "confirm_quit": "セッションを終了しますか？\nここまでの記録は保存されています。\n\nY: 終了    N: 続ける",
        "wrong": "違います",
        "right": "正解",
        "reveal": "この人でした",
        "calibrate": "クレジットカード（または同じ大きさのカード）を画面に当ててください。\n"
                     "矢印キーで枠の幅をカードに合わせ、スペースキーを押してください。",
        "slow_display": "この画面は更新が遅すぎて歩く人を表示できません。別の画面を使ってください。",
        "too_small": "ウィンドウが小さすぎます。大きくする（または全画面にする）と再読み込みしてください。",
        "download": "ありがとうございました。セッションは終了です。\n"
                    "下のリンクから結果をダウンロードし、そのファイルを実験者に送ってください。\n"
                    "その後このページを閉じてください。",
        "download_link": "結果をダウンロード",
        "sent": "ありがとうございました。セッションは終了し、結果は送信されました。\nこのページを閉じてください。",
        "stopped_download": "セッションは中断されました。ここまでの記録は保存されています。\n"
                            "下のリンクから結果をダウンロードし、"
                            "そのファイルを実験者に送ってください。\nその後このページを閉じてください。",
        "stopped_sent": "セッションは中断されました。ここまでの記録は保存され、送信されました。\n"
                        "このページを閉じてください。",
        "loading": "実験を読み込んでいます: {percent} %",
        "length": "この実験の所要時間は約{minutes}分です（歩く人を探す短い試行が{trials}回）。",
        "link_incomplete": "このリンクは不完全です。研究を見つけたページからもう一度開いてください。",
        "study_full": "申し訳ありません。この研究の募集は終了しました。研究を見つけたページで返却してください。",
        "preview": "これはプレビューです。課題を受諾すると研究が始まります。",
        "code": "完了コード: {code}",
        "code_aborted": "中断したセッションのコード（完了コードではありません）: {code}",
        "code_screened_out": "この画面では実施できなかったセッションのコード（完了コードではありません）: {code}",
        "sending_back": "元のページに戻ります。",
        "return_link": "その後、元のページに戻る",
        "broken": "問題が起きたため、研究を実行できません。"
                  "実験者に知らせてください（詳細はブラウザのコンソールにあります）。",
        "display_restore": "ウィンドウが変わりました（大きさ、拡大率、全画面、または非表示）。\n"
                           "元に戻してください（同じ拡大率、十分な大きさ）。このページを前面に表示したままにしてください。",
        "display_fullscreen": "全画面表示が解除されました。\n\nスペースキーで全画面表示に戻ります。",
        "display_back": "ウィンドウが元に戻りました。この試行をもう一度行います。\n\nスペースキーで続けます。",
    },
}

# fonts that cover Japanese, then fonts for Latin text only
_CANDIDATES = {
    "ja": ["/usr/share/fonts/opentype/ipafont-gothic/ipag.ttf", "/usr/share/fonts/truetype/fonts-japanese-gothic.ttf",
           "/usr/share/fonts/opentype/noto/NotoSansCJK-Regular.ttc",
           "/usr/share/fonts/truetype/takao-gothic/TakaoGothic.ttf",
           "/usr/share/fonts/truetype/vlgothic/VL-Gothic-Regular.ttf",
           "/System/Library/Fonts/ヒラギノ角ゴシック W3.ttc",
           "C:/Windows/Fonts/msgothic.ttc"],
    "en": ["/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
           "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
           "/System/Library/Fonts/Helvetica.ttc", "C:/Windows/Fonts/arial.ttf"],
}


class FontError(CommandError, RuntimeError):
    pass


@lru_cache(maxsize=None)
def find_font(language: str) -> str | None:
    """Path of a font that can show `language`; None means Pillow's built-in font (Latin only)."""
    for path in _CANDIDATES[language] + (_CANDIDATES["ja"] if language == "en" else []):
        if Path(path).is_file():
            return path
    if shutil.which("fc-match"):
        query = "sans-serif:lang=ja" if language == "ja" else "sans-serif"
        try:
            found = subprocess.run(["fc-match", "-f", "%{file}", query], capture_output=True, text=True,
                                   timeout=5).stdout
        except (OSError, subprocess.TimeoutExpired):
            found = ""
        if found and Path(found).is_file():
            return found
    if language == "ja":
        raise FontError("no Japanese font found; install one (Debian: apt-get install fonts-ipafont-gothic)")
    return None


def render_text(text: str, language: str, size_px: int, colour=(1.0, 1.0, 1.0),
                *, line_spacing: float = 0.5) -> np.ndarray:
    """(h, w, 4) uint8 RGBA image of centred multi-line text, transparent background; lines
    `line_spacing` text heights apart beyond the font's own line height."""
    path = find_font(language)
    font = ImageFont.truetype(path, size_px) if path else ImageFont.load_default(size_px)
    spacing = int(round(line_spacing * size_px))
    probe = ImageDraw.Draw(Image.new("RGBA", (1, 1)))
    left, top, right, bottom = probe.multiline_textbbox((0, 0), text, font=font, align="center", spacing=spacing)
    img = Image.new("RGBA", (int(np.ceil(right - left)) + 8, int(np.ceil(bottom - top)) + 8), (0, 0, 0, 0))
    fill = tuple(int(round(255 * c)) for c in colour) + (255,)
    ImageDraw.Draw(img).multiline_text((4 - left, 4 - top), text, font=font, fill=fill, align="center",
                                       spacing=spacing)
    return np.asarray(img)
