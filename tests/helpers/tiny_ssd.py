"""A small valid .ssd text (two components, one connection), for the reader's and the safety checks' tests."""

from __future__ import annotations

import textwrap


HEAD = (
    '<?xml version="1.0" encoding="UTF-8"?>\n'
    '<ssd:SystemStructureDescription xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" '
    'xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" '
    'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" '
    'xmlns:osp="http://opensimulationplatform.com/SSP/OSPAnnotations" '
    'xmlns:escmrac="urn:escmrac:ssp-annotations:1" version="1.0" name="tiny">\n'
)


UNITS = """
  <ssd:Units>
    <ssc:Unit name="m"><ssc:BaseUnit m="1"/></ssc:Unit>
    <ssc:Unit name="mm"><ssc:BaseUnit m="1" factor="0.001"/></ssc:Unit>
    <ssc:Unit name="s"><ssc:BaseUnit s="1"/></ssc:Unit>
    <ssc:Unit name="K"><ssc:BaseUnit K="1"/></ssc:Unit>
    <ssc:Unit name="degC"><ssc:BaseUnit K="1" offset="273.15"/></ssc:Unit>
  </ssd:Units>
"""


def tiny(start_unit="m", end_unit="m", transform="", connection_attrs="", a_extra="", b_extra="", after=""):
    """Two components A.y -> B.u with the given connector units and connection contents."""

    def unit(u):
        return f' unit="{u}"' if u else ""

    return (
        HEAD
        + textwrap.dedent(f"""
      <ssd:System name="tiny">
        <ssd:Elements>
          <ssd:Component name="A" source="resources/A.fmu">
            <ssd:Connectors>
              <ssd:Connector name="y" kind="output"><ssc:Real{unit(start_unit)}/></ssd:Connector>
            </ssd:Connectors>
            {a_extra}
          </ssd:Component>
          <ssd:Component name="B" source="resources/B.fmu">
            <ssd:Connectors>
              <ssd:Connector name="u" kind="input"><ssc:Real{unit(end_unit)}/></ssd:Connector>
            </ssd:Connectors>
            {b_extra}
          </ssd:Component>
        </ssd:Elements>
        <ssd:Connections>
          <ssd:Connection startElement="A" startConnector="y" endElement="B" endConnector="u"
                          {connection_attrs}>
            {transform}
          </ssd:Connection>
        </ssd:Connections>
      </ssd:System>
    """)
        + UNITS
        + after
        + "</ssd:SystemStructureDescription>\n"
    )
