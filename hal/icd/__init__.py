"""The interface document both computers share: the Appendix G codec (:mod:`.protocol`), the
attitude board's design values and count conversions (:mod:`.board`) and the pointing laws'
common definition (:mod:`.pointing`). Pure: no I/O, nothing of the flight software."""
