"""Evidence theory for loop hypotheses: Dempster-Shafer mass functions and the filter built on them."""
