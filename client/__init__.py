"""emoface.client: the reference client (decoder session, face model, renderers, browser player)."""
