"""Stage 2, embed: frozen-encoder patch tokens cached once per dataset (``rdino embed``), optionally PCA-compressed
(``rdino compress``)."""
