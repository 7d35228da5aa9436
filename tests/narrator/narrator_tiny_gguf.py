"""Writes a tiny random-weight llama GGUF for the narrator's runtime tests (needs ``gguf``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

#: ChatML, as SmolLM2 and Qwen2.5 use; xllamacpp renders it with its Jinja engine.
CHATML = (
    "{% for m in messages %}<|im_start|>{{ m['role'] }}\n{{ m['content'] }}<|im_end|>\n{% endfor %}"
    "{% if add_generation_prompt %}<|im_start|>assistant\n{% endif %}"
)


def write_tiny_gguf(path: Path, *, seed: int = 0, chat_template: str = CHATML) -> Path:
    """A ~0.5 MB llama-architecture GGUF with random weights and a small SentencePiece vocab.

    Vocabulary: control tokens, the 128 ASCII byte-fallback tokens (no high bytes, so
    generation stays valid UTF-8), printable ASCII characters and a few words.  Two
    layers of width 64: xllamacpp loads it in ~20 ms and generates ~10 k tokens/s.
    """
    import gguf

    rng = np.random.default_rng(seed)
    T = gguf.TokenType
    tokens: list[bytes] = []
    scores: list[float] = []
    types: list[int] = []

    def add(piece: str, score: float, ttype: int) -> None:
        tokens.append(piece.encode("utf-8"))
        scores.append(score)
        types.append(ttype)

    add("<unk>", 0.0, T.UNKNOWN)
    add("<s>", 0.0, T.CONTROL)
    add("</s>", 0.0, T.CONTROL)
    add("<|im_start|>", 0.0, T.CONTROL)
    add("<|im_end|>", 0.0, T.CONTROL)
    for b in range(128):
        add(f"<0x{b:02X}>", 0.0, T.BYTE)
    add("\u2581", -1.0, T.NORMAL)
    for c in range(33, 127):
        add(chr(c), -2.0, T.NORMAL)
    for w in ("the drone is hovering battery at percent operator verified gesture left right "
              "up down forward back follow search landing mode low").split():
        add("\u2581" + w, -0.5, T.NORMAL)
    n_vocab, n_embd, n_ff, n_head, n_layer = len(tokens), 64, 128, 4, 2

    w = gguf.GGUFWriter(str(path), "llama")
    w.add_context_length(1024)
    w.add_embedding_length(n_embd)
    w.add_block_count(n_layer)
    w.add_feed_forward_length(n_ff)
    w.add_head_count(n_head)
    w.add_head_count_kv(n_head)
    w.add_rope_dimension_count(n_embd // n_head)
    w.add_layer_norm_rms_eps(1e-5)
    w.add_vocab_size(n_vocab)
    w.add_file_type(gguf.LlamaFileType.ALL_F32)
    w.add_tokenizer_model("llama")
    w.add_token_list(tokens)
    w.add_token_scores(scores)
    w.add_token_types(types)
    w.add_bos_token_id(1)
    w.add_eos_token_id(4)  # <|im_end|> ends a turn
    w.add_unk_token_id(0)
    w.add_add_bos_token(False)
    w.add_chat_template(chat_template)

    def rnd(*shape: int) -> np.ndarray:
        return (rng.standard_normal(shape) * 0.3).astype(np.float32)

    ones = np.ones(n_embd, np.float32)
    w.add_tensor("token_embd.weight", rnd(n_vocab, n_embd))
    w.add_tensor("output_norm.weight", ones)
    w.add_tensor("output.weight", rnd(n_vocab, n_embd))
    for i in range(n_layer):
        b = f"blk.{i}."
        w.add_tensor(b + "attn_norm.weight", ones)
        for name in ("attn_q", "attn_k", "attn_v", "attn_output"):
            w.add_tensor(b + name + ".weight", rnd(n_embd, n_embd))
        w.add_tensor(b + "ffn_norm.weight", ones)
        w.add_tensor(b + "ffn_gate.weight", rnd(n_ff, n_embd))
        w.add_tensor(b + "ffn_up.weight", rnd(n_ff, n_embd))
        w.add_tensor(b + "ffn_down.weight", rnd(n_embd, n_ff))
    w.write_header_to_file()
    w.write_kv_data_to_file()
    w.write_tensors_to_file()
    w.close()
    return path
