"""The edge that writes for people: the Markdown/HTML report and the figures."""
