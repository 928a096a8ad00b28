<?xml version="1.0" encoding="UTF-8"?>

<!-- generated on 2026-12-12 10:36:20.746846 by Eclipse SUMO -c v1.28.0
<configuration>
    <net-file value="/tmp/rucache/towns/town01_grid_b40e51b674e9/town.net.xml"/>
    <additional-files value="/tmp/exp/dm/vtypes.add.xml"/>
    <output-trip-file value="/tmp/exp/dm/pedestrians.trips.xml"/>
    <persons value="True"/>
    <prefix value="p"/>
    <trip-attributes value="type=&quot;walker&quot; departPos=&quot;random&quot;"/>
    <seed value="9"/>
    <min-distance value="60.0"/>
    <max-distance value="600.0"/>
    <end value="180.0"/>
    <insertion-density value="300.0"/>
    <random-depart value="True"/>
</configuration>
-->

<!-- generated on 2026-12-12T10:36:20.710808+00:00 by Eclipse SUMO duarouter 1.28.0
<duarouterConfiguration xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/duarouterConfiguration.xsd">

    <input>
        <net-file value="/tmp/rucache/towns/town01_grid_b40e51b674e9/town.net.xml"/>
        <additional-files value="/tmp/exp/dm/vtypes.add.xml"/>
        <route-files value="/tmp/exp/dm/pedestrians.trips.xml"/>
    </input>

    <output>
        <output-file value="routes.rou.xml"/>
        <alternatives-output value="NUL"/>
    </output>

    <report>
        <no-warnings value="true"/>
        <ignore-errors value="true"/>
        <no-step-log value="true"/>
    </report>

</duarouterConfiguration>
-->

<routes xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/routes_file.xsd">
    <vType id="walker" length="0.35" speedFactor="normc(1.00,0.15,0.60,1.40)" vClass="pedestrian" width="0.55" height="1.75"/>
    <person id="p0" type="walker" depart="0.15" departPos="random">
        <walk edges="C3C4 C4B4 B4A4 top0A4"/>
    </person>
    <person id="p1" type="walker" depart="0.87" departPos="random">
        <walk edges="A1A2 A0A1 B0A0"/>
    </person>
    <person id="p2" type="walker" depart="1.67" departPos="random">
        <walk edges="A4B4 B3B4 B2B3 C2B2 D2C2"/>
    </person>
    <person id="p3" type="walker" depart="2.03" departPos="random">
        <walk edges="B0bottom1 B0C0 D0C0 E0D0"/>
    </person>
    <person id="p4" type="walker" depart="2.28" departPos="random">
        <walk edges="D0E0 D0D1 D2D1"/>
    </person>
    <person id="p5" type="walker" depart="2.46" departPos="random">
        <walk edges="bottom1B0 B0B1 B1B2 B2C2 C2C3 C3D3 E3D3 E3E4"/>
    </person>
    <person id="p6" type="walker" depart="2.64" departPos="random">
        <walk edges="C1C0 C2C1 C3C2 C3B3 B3B4 B4A4 top0A4"/>
    </person>
    <person id="p7" type="walker" depart="3.69" departPos="random">
        <walk edges="C1D1 C1C2 C2C3 C3B3 B3B4"/>
    </person>
    <person id="p8" type="walker" depart="3.69" departPos="random">
        <walk edges="C4C3 C3C2 B2C2 B1B2 B0B1"/>
    </person>
    <person id="p9" type="walker" depart="4.05" departPos="random">
        <walk edges="bottom1B0 B0B1 B1B2 B2C2 C3C2 C4C3 D4C4"/>
    </person>
    <person id="p10" type="walker" depart="5.51" departPos="random">
        <walk edges="A2left2 A3A2 A4A3 top0A4"/>
    </person>
    <person id="p11" type="walker" depart="6.18" departPos="random">
        <walk edges="D0E0 D0D1 D1D2 D2C2 C2B2 B2B3"/>
    </person>
    <person id="p12" type="walker" depart="6.77" departPos="random">
        <walk edges="D3D2 D3E3 right3E3"/>
    </person>
    <person id="p13" type="walker" depart="7.69" departPos="random">
        <walk edges="C0C1 C0B0 A0B0"/>
    </person>
    <person id="p14" type="walker" depart="7.69" departPos="random">
        <walk edges="B0bottom1 B1B0 B1A1 A1left1"/>
    </person>
    <person id="p15" type="walker" depart="7.90" departPos="random">
        <walk edges="D0bottom3 D1D0 D2D1 D2C2 C2C3 C3B3 B4B3"/>
    </person>
    <person id="p16" type="walker" depart="7.92" departPos="random">
        <walk edges="bottom2C0 C1C0 C1B1 B1A1"/>
    </person>
    <person id="p17" type="walker" depart="7.97" departPos="random">
        <walk edges="A0B0 B0B1 B1B2 B2C2 C2C3 C3D3"/>
    </person>
    <person id="p18" type="walker" depart="9.18" departPos="random">
        <walk edges="A3B3 B4B3"/>
    </person>
    <person id="p19" type="walker" depart="9.92" departPos="random">
        <walk edges="B1C1 B0B1"/>
    </person>
    <person id="p20" type="walker" depart="10.33" departPos="random">
        <walk edges="D4C4 E4D4 E3E4 E2E3 right2E2"/>
    </person>
    <person id="p21" type="walker" depart="10.74" departPos="random">
        <walk edges="C1B1 C1C2 C2C3 C3C4 D4C4"/>
    </person>
    <person id="p22" type="walker" depart="11.62" departPos="random">
        <walk edges="B4C4 A4B4 left4A4"/>
    </person>
    <person id="p23" type="walker" depart="12.69" departPos="random">
        <walk edges="D1D2 D1C1 B1C1 A1B1 A1A0 A0left0"/>
    </person>
    <person id="p24" type="walker" depart="12.87" departPos="random">
        <walk edges="E2E1 D1E1 C1D1 B1C1 B1B0"/>
    </person>
    <person id="p25" type="walker" depart="13.23" departPos="random">
        <walk edges="A1A2 A0A1 A0bottom0"/>
    </person>
    <person id="p26" type="walker" depart="15.13" departPos="random">
        <walk edges="bottom0A0 A0B0 B0C0 C0D0 E0D0 E1E0"/>
    </person>
    <person id="p27" type="walker" depart="15.21" departPos="random">
        <walk edges="C0D0 D0D1 D1D2"/>
    </person>
    <person id="p28" type="walker" depart="15.54" departPos="random">
        <walk edges="E1D1 D1C1 C1B1 B1B2 B2A2 A2A3"/>
    </person>
    <person id="p29" type="walker" depart="15.72" departPos="random">
        <walk edges="right3E3 D3E3 C3D3 C2C3 B2C2 B1B2 B1A1 A1left1"/>
    </person>
    <person id="p30" type="walker" depart="15.90" departPos="random">
        <walk edges="D2C2 D2D1 D1D0 D0C0"/>
    </person>
    <person id="p31" type="walker" depart="16.23" departPos="random">
        <walk edges="bottom1B0 B0C0 C0bottom2"/>
    </person>
    <person id="p32" type="walker" depart="16.54" departPos="random">
        <walk edges="D4top3 D3D4 C3D3 B3C3 A3B3 A2A3 left2A2"/>
    </person>
    <person id="p33" type="walker" depart="16.82" departPos="random">
        <walk edges="C0C1 D0C0 D0D1"/>
    </person>
    <person id="p34" type="walker" depart="17.74" departPos="random">
        <walk edges="left2A2 A2A1 A1A0"/>
    </person>
    <person id="p35" type="walker" depart="17.82" departPos="random">
        <walk edges="top1B4 B4B3"/>
    </person>
    <person id="p36" type="walker" depart="18.54" departPos="random">
        <walk edges="C3C4 C3B3 B3B4"/>
    </person>
    <person id="p37" type="walker" depart="19.49" departPos="random">
        <walk edges="E3right3 E3E2 E2E1 D1E1 D0D1 D0bottom3"/>
    </person>
    <person id="p38" type="walker" depart="19.56" departPos="random">
        <walk edges="E2E1 E2D2 D2C2 C2B2 B2A2 A3A2"/>
    </person>
    <person id="p39" type="walker" depart="19.77" departPos="random">
        <walk edges="E0E1 E1D1 D1C1 C1B1 B1B2"/>
    </person>
    <person id="p40" type="walker" depart="20.46" departPos="random">
        <walk edges="B2C2 C2C3 C3C4"/>
    </person>
    <person id="p41" type="walker" depart="20.49" departPos="random">
        <walk edges="A1left1 A1A2 A2A3 A3A4 A4B4 C4B4 D4C4 E4D4 right4E4"/>
    </person>
    <person id="p42" type="walker" depart="21.21" departPos="random">
        <walk edges="C2B2 C2C3 D3C3 D3D4 D4E4 right4E4"/>
    </person>
    <person id="p43" type="walker" depart="21.26" departPos="random">
        <walk edges="B0B1 B1B2 B2B3 B3C3 D3C3 D4D3"/>
    </person>
    <person id="p44" type="walker" depart="21.28" departPos="random">
        <walk edges="E3right3 D3E3 D4D3"/>
    </person>
    <person id="p45" type="walker" depart="21.56" departPos="random">
        <walk edges="C2C3 C1C2 C0C1 B0C0 A0B0 A0bottom0"/>
    </person>
    <person id="p46" type="walker" depart="21.59" departPos="random">
        <walk edges="C3B3 C3C2 C1C2"/>
    </person>
    <person id="p47" type="walker" depart="21.90" departPos="random">
        <walk edges="right3E3 E3D3 D3C3 C3C4 C4B4 top1B4"/>
    </person>
    <person id="p48" type="walker" depart="22.03" departPos="random">
        <walk edges="right4E4 E4D4 D4C4 top2C4"/>
    </person>
    <person id="p49" type="walker" depart="23.23" departPos="random">
        <walk edges="B0A0 A0left0"/>
    </person>
    <person id="p50" type="walker" depart="23.56" departPos="random">
        <walk edges="B3C3 B3B2 B2B1 A1B1 A0A1"/>
    </person>
    <person id="p51" type="walker" depart="23.74" departPos="random">
        <walk edges="A3B3 B3C3 C2C3 D2C2 D2D1"/>
    </person>
    <person id="p52" type="walker" depart="24.33" departPos="random">
        <walk edges="B1A1 B1B2 C2B2 D2C2 D3D2"/>
    </person>
    <person id="p53" type="walker" depart="24.36" departPos="random">
        <walk edges="C1C0 C2C1 C3C2 C3B3 B3A3"/>
    </person>
    <person id="p54" type="walker" depart="24.38" departPos="random">
        <walk edges="top1B4 B3B4 B2B3 B1B2 B0B1 B0C0"/>
    </person>
    <person id="p55" type="walker" depart="25.64" departPos="random">
        <walk edges="left0A0 A0B0 B0C0 C0D0 D0bottom3"/>
    </person>
    <person id="p56" type="walker" depart="25.74" departPos="random">
        <walk edges="D4top3 D4C4 B4C4 A4B4"/>
    </person>
    <person id="p57" type="walker" depart="25.92" departPos="random">
        <walk edges="E2E1 D1E1 C1D1 B1C1 A1B1 left1A1"/>
    </person>
    <person id="p58" type="walker" depart="26.62" departPos="random">
        <walk edges="B0bottom1 B1B0 B2B1 B3B2 B3B4 C4B4"/>
    </person>
    <person id="p59" type="walker" depart="26.85" departPos="random">
        <walk edges="D4E4 C4D4 C4B4"/>
    </person>
    <person id="p60" type="walker" depart="27.05" departPos="random">
        <walk edges="E2E3 E3D3 D4D3"/>
    </person>
    <person id="p61" type="walker" depart="27.95" departPos="random">
        <walk edges="B4B3 B3C3 C2C3 D2C2 E2D2 E1E2 E0E1"/>
    </person>
    <person id="p62" type="walker" depart="28.15" departPos="random">
        <walk edges="E3D3 C3D3"/>
    </person>
    <person id="p63" type="walker" depart="28.44" departPos="random">
        <walk edges="D2D3 D4D3 D4C4"/>
    </person>
    <person id="p64" type="walker" depart="30.26" departPos="random">
        <walk edges="C4C3 C3C2 B2C2 A2B2"/>
    </person>
    <person id="p65" type="walker" depart="31.03" departPos="random">
        <walk edges="C2B2 D2C2 E2D2 E3E2"/>
    </person>
    <person id="p66" type="walker" depart="33.85" departPos="random">
        <walk edges="E1E2 E1D1 D1C1 C1B1 B1A1 A2A1"/>
    </person>
    <person id="p67" type="walker" depart="34.23" departPos="random">
        <walk edges="C4C3 C3D3 D2D3"/>
    </person>
    <person id="p68" type="walker" depart="34.33" departPos="random">
        <walk edges="D0bottom3 D1D0 D2D1 D2C2 C2C3 C3B3 B4B3 A4B4"/>
    </person>
    <person id="p69" type="walker" depart="34.46" departPos="random">
        <walk edges="D4D3 D2D3 D1D2 E1D1 E0E1 E0right0"/>
    </person>
    <person id="p70" type="walker" depart="34.77" departPos="random">
        <walk edges="D1C1 D1D2 E2D2 right2E2"/>
    </person>
    <person id="p71" type="walker" depart="35.13" departPos="random">
        <walk edges="D2D1 C1D1 B1C1 B0B1 A0B0"/>
    </person>
    <person id="p72" type="walker" depart="35.67" departPos="random">
        <walk edges="B3B4 B3C3 C2C3 C1C2 D1C1 E1D1"/>
    </person>
    <person id="p73" type="walker" depart="35.85" departPos="random">
        <walk edges="A2A3 A4A3 top0A4"/>
    </person>
    <person id="p74" type="walker" depart="35.97" departPos="random">
        <walk edges="E0right0 E0E1 E1E2 E2right2"/>
    </person>
    <person id="p75" type="walker" depart="36.67" departPos="random">
        <walk edges="B0A0 A0A1"/>
    </person>
    <person id="p76" type="walker" depart="38.59" departPos="random">
        <walk edges="bottom4E0 E0D0 D0D1"/>
    </person>
    <person id="p77" type="walker" depart="38.82" departPos="random">
        <walk edges="C3C2 C1C2 C0C1 D0C0 D0E0"/>
    </person>
    <person id="p78" type="walker" depart="38.85" departPos="random">
        <walk edges="E3D3 D3D2 C2D2 C1C2 C1B1"/>
    </person>
    <person id="p79" type="walker" depart="40.56" departPos="random">
        <walk edges="E3D3 D3C3 C3B3 B3B4 B4A4 A4top0"/>
    </person>
    <person id="p80" type="walker" depart="41.46" departPos="random">
        <walk edges="top2C4 C3C4 C2C3 D2C2 D1D2 E1D1 E0E1 E0right0"/>
    </person>
    <person id="p81" type="walker" depart="42.23" departPos="random">
        <walk edges="B4C4 C4C3"/>
    </person>
    <person id="p82" type="walker" depart="43.28" departPos="random">
        <walk edges="left0A0 A0A1 A1A2 A2B2 B3B2 B4B3 B4top1"/>
    </person>
    <person id="p83" type="walker" depart="43.33" departPos="random">
        <walk edges="top0A4 A4B4 B3B4 B2B3"/>
    </person>
    <person id="p84" type="walker" depart="44.21" departPos="random">
        <walk edges="E3right3 D3E3 D3D2"/>
    </person>
    <person id="p85" type="walker" depart="44.36" departPos="random">
        <walk edges="E4E3 D3E3 C3D3 C2C3 B2C2 A2B2 A2A1"/>
    </person>
    <person id="p86" type="walker" depart="44.95" departPos="random">
        <walk edges="C2C1 C3C2 C3C4"/>
    </person>
    <person id="p87" type="walker" depart="45.59" departPos="random">
        <walk edges="E4E3 D4E4 C4D4 C3C4"/>
    </person>
    <person id="p88" type="walker" depart="46.00" departPos="random">
        <walk edges="A1A2 A1B1 B1B0"/>
    </person>
    <person id="p89" type="walker" depart="47.69" departPos="random">
        <walk edges="D2C2 C2B2 B2A2 A2A3"/>
    </person>
    <person id="p90" type="walker" depart="48.03" departPos="random">
        <walk edges="E3D3 D2D3 D1D2 D0D1 bottom3D0"/>
    </person>
    <person id="p91" type="walker" depart="48.13" departPos="random">
        <walk edges="B3B4 C3B3 C4C3"/>
    </person>
    <person id="p92" type="walker" depart="49.49" departPos="random">
        <walk edges="B3B4 B2B3 B1B2 A1B1"/>
    </person>
    <person id="p93" type="walker" depart="49.90" departPos="random">
        <walk edges="E2D2 D3D2 D3C3 C3C4 C4B4 B4A4 A4top0"/>
    </person>
    <person id="p94" type="walker" depart="50.59" departPos="random">
        <walk edges="A2B2 A2A3 A4A3 left4A4"/>
    </person>
    <person id="p95" type="walker" depart="50.92" departPos="random">
        <walk edges="A2left2 B2A2 C2B2 D2C2 D2E2 E2right2"/>
    </person>
    <person id="p96" type="walker" depart="51.18" departPos="random">
        <walk edges="E4E3 D3E3 C3D3 B3C3 B2B3"/>
    </person>
    <person id="p97" type="walker" depart="51.56" departPos="random">
        <walk edges="C1B1 B1B2"/>
    </person>
    <person id="p98" type="walker" depart="51.64" departPos="random">
        <walk edges="E1D1 D2D1 D2C2 C2C3 C4C3 C4B4 top1B4"/>
    </person>
    <person id="p99" type="walker" depart="51.69" departPos="random">
        <walk edges="E2E1 E3E2 E3D3 D3C3 C3C4 C4top2"/>
    </person>
    <person id="p100" type="walker" depart="51.85" departPos="random">
        <walk edges="D1C1 C2C1 C2B2"/>
    </person>
    <person id="p101" type="walker" depart="51.85" departPos="random">
        <walk edges="E1E0 E2E1 E2D2 D2C2 C2C3 C3B3 B3A3"/>
    </person>
    <person id="p102" type="walker" depart="53.10" departPos="random">
        <walk edges="B2B1 B1C1 C0C1 D0C0 E0D0 E0right0"/>
    </person>
    <person id="p103" type="walker" depart="53.46" departPos="random">
        <walk edges="B2B3 C3B3 C3C4 C4D4 top3D4"/>
    </person>
    <person id="p104" type="walker" depart="53.82" departPos="random">
        <walk edges="E1right1 E1E0 D0E0 C0D0 B0C0"/>
    </person>
    <person id="p105" type="walker" depart="54.10" departPos="random">
        <walk edges="A0bottom0 A1A0 B1A1 C1B1 C1C2 C2D2 D2E2"/>
    </person>
    <person id="p106" type="walker" depart="54.62" departPos="random">
        <walk edges="A4A3 A4B4 C4B4 C4top2"/>
    </person>
    <person id="p107" type="walker" depart="54.90" departPos="random">
        <walk edges="D3C3 E3D3 E4E3"/>
    </person>
    <person id="p108" type="walker" depart="55.97" departPos="random">
        <walk edges="C1C2 C1D1 D1D0"/>
    </person>
    <person id="p109" type="walker" depart="56.49" departPos="random">
        <walk edges="E4E3 D4E4 C4D4 B4C4 A4B4 A4A3"/>
    </person>
    <person id="p110" type="walker" depart="56.92" departPos="random">
        <walk edges="C0B0 C0C1 C1C2 C2C3 C3D3 E3D3 E4E3"/>
    </person>
    <person id="p111" type="walker" depart="57.21" departPos="random">
        <walk edges="C0D0 D0D1 E1D1 right1E1"/>
    </person>
    <person id="p112" type="walker" depart="58.56" departPos="random">
        <walk edges="C0bottom2 C1C0 C2C1 C2C3 C3D3"/>
    </person>
    <person id="p113" type="walker" depart="59.85" departPos="random">
        <walk edges="C1B1 B1B2"/>
    </person>
    <person id="p114" type="walker" depart="59.90" departPos="random">
        <walk edges="C3C2 B2C2 A2B2 left2A2"/>
    </person>
    <person id="p115" type="walker" depart="60.23" departPos="random">
        <walk edges="right2E2 E3E2 D3E3"/>
    </person>
    <person id="p116" type="walker" depart="60.28" departPos="random">
        <walk edges="B2B3 B2C2 C2D2 D2D1"/>
    </person>
    <person id="p117" type="walker" depart="60.33" departPos="random">
        <walk edges="A4left4 A4A3 A3A2 A2A1 A1left1"/>
    </person>
    <person id="p118" type="walker" depart="62.00" departPos="random">
        <walk edges="E3right3 D3E3 D3C3 C3B3 B3A3"/>
    </person>
    <person id="p119" type="walker" depart="63.31" departPos="random">
        <walk edges="A4top0 A4B4 B4C4 C4D4 D4E4 E4right4"/>
    </person>
    <person id="p120" type="walker" depart="63.92" departPos="random">
        <walk edges="A3B3 A2A3 B2A2"/>
    </person>
    <person id="p121" type="walker" depart="64.56" departPos="random">
        <walk edges="A4left4 A4A3 A3A2 left2A2"/>
    </person>
    <person id="p122" type="walker" depart="68.97" departPos="random">
        <walk edges="E0E1 E0D0 D0C0 C0B0 B0B1"/>
    </person>
    <person id="p123" type="walker" depart="69.03" departPos="random">
        <walk edges="A2A1 A3A2 left3A3"/>
    </person>
    <person id="p124" type="walker" depart="70.15" departPos="random">
        <walk edges="A3left3 B3A3 C3B3 C2C3 C1C2 D1C1 D1E1 E1E0"/>
    </person>
    <person id="p125" type="walker" depart="70.36" departPos="random">
        <walk edges="E0bottom4 E1E0 E2E1 E2D2 D2D3"/>
    </person>
    <person id="p126" type="walker" depart="70.44" departPos="random">
        <walk edges="C4C3 C3C2 C2C1"/>
    </person>
    <person id="p127" type="walker" depart="71.44" departPos="random">
        <walk edges="B3B2 B3C3 D3C3 D4D3"/>
    </person>
    <person id="p128" type="walker" depart="72.08" departPos="random">
        <walk edges="A4left4 B4A4 B4C4 C4C3"/>
    </person>
    <person id="p129" type="walker" depart="72.08" departPos="random">
        <walk edges="B2C2 B1B2 C1B1"/>
    </person>
    <person id="p130" type="walker" depart="72.67" departPos="random">
        <walk edges="left1A1 B1A1 B1B2 B2C2 D2C2"/>
    </person>
    <person id="p131" type="walker" depart="74.33" departPos="random">
        <walk edges="A0A1 B1A1 B1B2 B2C2 D2C2 E2D2 E3E2"/>
    </person>
    <person id="p132" type="walker" depart="74.56" departPos="random">
        <walk edges="bottom4E0 E1E0 E2E1"/>
    </person>
    <person id="p133" type="walker" depart="75.00" departPos="random">
        <walk edges="D0E0 C0D0 B0C0 bottom1B0"/>
    </person>
    <person id="p134" type="walker" depart="75.10" departPos="random">
        <walk edges="right3E3 D3E3 C3D3 B3C3 B3B2"/>
    </person>
    <person id="p135" type="walker" depart="76.74" departPos="random">
        <walk edges="A4top0 A3A4 A2A3 A1A2 B1A1 B0B1 C0B0"/>
    </person>
    <person id="p136" type="walker" depart="76.77" departPos="random">
        <walk edges="A0bottom0 A1A0 A2A1 B2A2"/>
    </person>
    <person id="p137" type="walker" depart="77.38" departPos="random">
        <walk edges="A2A3 A1A2 A0A1 A0B0"/>
    </person>
    <person id="p138" type="walker" depart="78.18" departPos="random">
        <walk edges="C1D1 B1C1 A1B1 A0A1"/>
    </person>
    <person id="p139" type="walker" depart="78.21" departPos="random">
        <walk edges="C4C3 C2C3 C1C2 C0C1 bottom2C0"/>
    </person>
    <person id="p140" type="walker" depart="79.90" departPos="random">
        <walk edges="E1E0 D1E1 C1D1 B1C1 A1B1"/>
    </person>
    <person id="p141" type="walker" depart="80.72" departPos="random">
        <walk edges="E1right1 E1E0 D0E0 C0D0 B0C0"/>
    </person>
    <person id="p142" type="walker" depart="81.10" departPos="random">
        <walk edges="E4D4 D4D3"/>
    </person>
    <person id="p143" type="walker" depart="82.13" departPos="random">
        <walk edges="D1D0 D2D1 D3D2 D3C3 C3B3"/>
    </person>
    <person id="p144" type="walker" depart="83.10" departPos="random">
        <walk edges="top2C4 C4C3 B3C3 B2B3 B2B1 B1B0"/>
    </person>
    <person id="p145" type="walker" depart="84.00" departPos="random">
        <walk edges="left2A2 A1A2 B1A1"/>
    </person>
    <person id="p146" type="walker" depart="84.38" departPos="random">
        <walk edges="A2left2 A2A1 A1B1 B1B0"/>
    </person>
    <person id="p147" type="walker" depart="84.72" departPos="random">
        <walk edges="A1A0 A2A1 A3A2 B3A3 B3B4 B4C4 D4C4 E4D4 E4top4"/>
    </person>
    <person id="p148" type="walker" depart="85.62" departPos="random">
        <walk edges="B0C0 C0C1 C1C2 D2C2"/>
    </person>
    <person id="p149" type="walker" depart="86.05" departPos="random">
        <walk edges="B3A3 B3B2 B1B2 B0B1 B0C0 C0bottom2"/>
    </person>
    <person id="p150" type="walker" depart="86.08" departPos="random">
        <walk edges="E3E4 E2E3 E1E2 D1E1 D1D0"/>
    </person>
    <person id="p151" type="walker" depart="86.15" departPos="random">
        <walk edges="B3A3 C3B3 D3C3 D2D3 D2E2 E2E1"/>
    </person>
    <person id="p152" type="walker" depart="87.05" departPos="random">
        <walk edges="A4B4 A4A3 A3A2 A2A1 A1A0"/>
    </person>
    <person id="p153" type="walker" depart="88.85" departPos="random">
        <walk edges="E0right0 D0E0 C0D0 bottom2C0"/>
    </person>
    <person id="p154" type="walker" depart="88.95" departPos="random">
        <walk edges="E2right2 E1E2 E0E1 E0right0"/>
    </person>
    <person id="p155" type="walker" depart="89.03" departPos="random">
        <walk edges="D2C2 C2C1 B1C1 B0B1"/>
    </person>
    <person id="p156" type="walker" depart="90.31" departPos="random">
        <walk edges="D2D1 C2D2"/>
    </person>
    <person id="p157" type="walker" depart="91.23" departPos="random">
        <walk edges="E1E0 D1E1 C1D1 C0C1"/>
    </person>
    <person id="p158" type="walker" depart="94.85" departPos="random">
        <walk edges="A2A1 A0A1 A0B0 B0bottom1"/>
    </person>
    <person id="p159" type="walker" depart="95.59" departPos="random">
        <walk edges="A4B4 B4C4 C3C4 D3C3 D3E3 E2E3 E1E2 E1right1"/>
    </person>
    <person id="p160" type="walker" depart="96.13" departPos="random">
        <walk edges="E0bottom4 D0E0 D0bottom3"/>
    </person>
    <person id="p161" type="walker" depart="97.36" departPos="random">
        <walk edges="B4C4 C4D4 D3D4 E3D3 E2E3 E1E2 E1right1"/>
    </person>
    <person id="p162" type="walker" depart="97.56" departPos="random">
        <walk edges="C3C2 C4C3 C4top2"/>
    </person>
    <person id="p163" type="walker" depart="98.13" departPos="random">
        <walk edges="B0bottom1 B1B0 B2B1 B3B2 B3B4 B4C4 D4C4 E4D4 top4E4"/>
    </person>
    <person id="p164" type="walker" depart="98.15" departPos="random">
        <walk edges="C3C2 C4C3 C4B4"/>
    </person>
    <person id="p165" type="walker" depart="98.67" departPos="random">
        <walk edges="B1A1 B1B2 C2B2 C3C2"/>
    </person>
    <person id="p166" type="walker" depart="98.95" departPos="random">
        <walk edges="C4B4 C4C3 C2C3 C2D2"/>
    </person>
    <person id="p167" type="walker" depart="101.46" departPos="random">
        <walk edges="E2E1 D1E1 C1D1 C0C1 C0B0"/>
    </person>
    <person id="p168" type="walker" depart="101.51" departPos="random">
        <walk edges="D3D4 D2D3 D1D2 D0D1 E0D0"/>
    </person>
    <person id="p169" type="walker" depart="102.05" departPos="random">
        <walk edges="A4A3 A4B4 B4C4 C4D4 D4E4 E4right4"/>
    </person>
    <person id="p170" type="walker" depart="102.51" departPos="random">
        <walk edges="A2A1 A2B2 B2B3"/>
    </person>
    <person id="p171" type="walker" depart="102.64" departPos="random">
        <walk edges="E4top4 E3E4 D3E3 C3D3 B3C3 A3B3"/>
    </person>
    <person id="p172" type="walker" depart="103.41" departPos="random">
        <walk edges="B3B2 B2C2 C2C1"/>
    </person>
    <person id="p173" type="walker" depart="103.64" departPos="random">
        <walk edges="right3E3 E3D3 D3C3 C3C4 C4B4 top1B4"/>
    </person>
    <person id="p174" type="walker" depart="103.74" departPos="random">
        <walk edges="B1B2 B2B3 B3B4 B4C4 D4C4"/>
    </person>
    <person id="p175" type="walker" depart="104.15" departPos="random">
        <walk edges="E4top4 E3E4 E2E3 E1E2 D1E1 D0D1"/>
    </person>
    <person id="p176" type="walker" depart="105.97" departPos="random">
        <walk edges="B4B3 B4A4 A4left4"/>
    </person>
    <person id="p177" type="walker" depart="106.72" departPos="random">
        <walk edges="A2A1 A1A2"/>
    </person>
    <person id="p178" type="walker" depart="106.97" departPos="random">
        <walk edges="A1A2 B1A1 C1B1 D1C1 E1D1 E1E2"/>
    </person>
    <person id="p179" type="walker" depart="107.10" departPos="random">
        <walk edges="D2D3 D2C2 B2C2 A2B2 A2A1"/>
    </person>
    <person id="p180" type="walker" depart="107.72" departPos="random">
        <walk edges="right2E2 E3E2 E3D3 D3D4 top3D4"/>
    </person>
    <person id="p181" type="walker" depart="107.92" departPos="random">
        <walk edges="C2C1 C1C0 C0bottom2"/>
    </person>
    <person id="p182" type="walker" depart="110.95" departPos="random">
        <walk edges="left0A0 A0A1 A1A2 A2B2 B2B3 B3C3 C4C3 D4C4 D4top3"/>
    </person>
    <person id="p183" type="walker" depart="111.10" departPos="random">
        <walk edges="E2E1 D1E1 C1D1 B1C1 B0B1"/>
    </person>
    <person id="p184" type="walker" depart="111.21" departPos="random">
        <walk edges="E1right1 E1E2 E2D2 D2C2 C3C2"/>
    </person>
    <person id="p185" type="walker" depart="112.03" departPos="random">
        <walk edges="B3A3 A4A3 left4A4"/>
    </person>
    <person id="p186" type="walker" depart="112.38" departPos="random">
        <walk edges="C1D1 B1C1 B1A1"/>
    </person>
    <person id="p187" type="walker" depart="113.23" departPos="random">
        <walk edges="A3A2 A1A2 A1B1"/>
    </person>
    <person id="p188" type="walker" depart="114.79" departPos="random">
        <walk edges="A2A3 A2B2 B2C2 C1C2 D1C1 D0D1"/>
    </person>
    <person id="p189" type="walker" depart="115.15" departPos="random">
        <walk edges="C0C1 C0B0 A0B0 A0bottom0"/>
    </person>
    <person id="p190" type="walker" depart="115.23" departPos="random">
        <walk edges="C4B4 B4A4 A4left4"/>
    </person>
    <person id="p191" type="walker" depart="115.97" departPos="random">
        <walk edges="B0B1 C1B1 C1C2 C2D2 E2D2 E2E3"/>
    </person>
    <person id="p192" type="walker" depart="116.79" departPos="random">
        <walk edges="C2D2 C1C2 C0C1 C0D0"/>
    </person>
    <person id="p193" type="walker" depart="118.00" departPos="random">
        <walk edges="D1D2 E2D2"/>
    </person>
    <person id="p194" type="walker" depart="118.28" departPos="random">
        <walk edges="D3E3 right3E3"/>
    </person>
    <person id="p195" type="walker" depart="118.72" departPos="random">
        <walk edges="E1E0 E0D0 D0C0 C0B0"/>
    </person>
    <person id="p196" type="walker" depart="119.56" departPos="random">
        <walk edges="B0C0 B0B1 B1B2 B3B2 A3B3"/>
    </person>
    <person id="p197" type="walker" depart="121.36" departPos="random">
        <walk edges="C1C0 C0D0"/>
    </person>
    <person id="p198" type="walker" depart="121.85" departPos="random">
        <walk edges="C1C2 D2C2 D2D3 D3E3"/>
    </person>
    <person id="p199" type="walker" depart="122.26" departPos="random">
        <walk edges="C0C1 C2C1 C3C2 C4C3"/>
    </person>
    <person id="p200" type="walker" depart="122.44" departPos="random">
        <walk edges="E0E1 right1E1"/>
    </person>
    <person id="p201" type="walker" depart="122.54" departPos="random">
        <walk edges="right4E4 E4E3 D3E3 D2D3 C2D2 C1C2 C1B1"/>
    </person>
    <person id="p202" type="walker" depart="123.67" departPos="random">
        <walk edges="C1C2 C2C3 C3C4 C4D4 top3D4"/>
    </person>
    <person id="p203" type="walker" depart="125.36" departPos="random">
        <walk edges="bottom0A0 left0A0"/>
    </person>
    <person id="p204" type="walker" depart="126.74" departPos="random">
        <walk edges="A3A4 B3A3 B3B4"/>
    </person>
    <person id="p205" type="walker" depart="127.41" departPos="random">
        <walk edges="C2C3 C3B3 B4B3"/>
    </person>
    <person id="p206" type="walker" depart="127.82" departPos="random">
        <walk edges="C3D3 E3D3 right3E3"/>
    </person>
    <person id="p207" type="walker" depart="127.90" departPos="random">
        <walk edges="C1C2 C0C1 D0C0"/>
    </person>
    <person id="p208" type="walker" depart="129.79" departPos="random">
        <walk edges="B4C4 C4D4 D3D4 D2D3"/>
    </person>
    <person id="p209" type="walker" depart="130.90" departPos="random">
        <walk edges="D1D0 C1D1 B1C1 B0B1"/>
    </person>
    <person id="p210" type="walker" depart="131.05" departPos="random">
        <walk edges="A1left1 B1A1 C1B1 C1C2 C2D2 E2D2 E2E3"/>
    </person>
    <person id="p211" type="walker" depart="132.54" departPos="random">
        <walk edges="E4top4 E3E4 E2E3 D2E2 C2D2 C1C2 C1C0 C0B0"/>
    </person>
    <person id="p212" type="walker" depart="132.72" departPos="random">
        <walk edges="B0bottom1 B1B0 B2B1 B2A2 A3A2"/>
    </person>
    <person id="p213" type="walker" depart="132.97" departPos="random">
        <walk edges="D3D4 D2D3 D2D1"/>
    </person>
    <person id="p214" type="walker" depart="133.69" departPos="random">
        <walk edges="right2E2 E1E2 E0E1"/>
    </person>
    <person id="p215" type="walker" depart="134.13" departPos="random">
        <walk edges="B0A0 B1B0 B2B1 B3B2 A3B3"/>
    </person>
    <person id="p216" type="walker" depart="134.82" departPos="random">
        <walk edges="A3left3 A3A2 A1A2 A0A1 A0B0"/>
    </person>
    <person id="p217" type="walker" depart="135.51" departPos="random">
        <walk edges="D0C0 D0D1 E1D1 E1E2 E2right2"/>
    </person>
    <person id="p218" type="walker" depart="135.92" departPos="random">
        <walk edges="C1D1 D1D2 D2D3 D3E3 E4E3 right4E4"/>
    </person>
    <person id="p219" type="walker" depart="136.33" departPos="random">
        <walk edges="B4A4 A4A3 A3A2"/>
    </person>
    <person id="p220" type="walker" depart="137.62" departPos="random">
        <walk edges="A1B1 B1B2 B2B3 B3C3 D3C3 E3D3 E3E4"/>
    </person>
    <person id="p221" type="walker" depart="137.90" departPos="random">
        <walk edges="E3E2 E2E1 D1E1 D0D1 C0D0 bottom2C0"/>
    </person>
    <person id="p222" type="walker" depart="138.49" departPos="random">
        <walk edges="E3right3 E3E2 D2E2 C2D2 C1C2 B1C1"/>
    </person>
    <person id="p223" type="walker" depart="138.72" departPos="random">
        <walk edges="C0bottom2 C1C0 C2C1 C2B2 B3B2"/>
    </person>
    <person id="p224" type="walker" depart="139.46" departPos="random">
        <walk edges="bottom3D0 D0C0 C0B0 B0A0 A0A1"/>
    </person>
    <person id="p225" type="walker" depart="139.51" departPos="random">
        <walk edges="B4A4 C4B4 D4C4 D4E4"/>
    </person>
    <person id="p226" type="walker" depart="140.82" departPos="random">
        <walk edges="D4C4 C4C3 B3C3 B2B3 B1B2 A1B1 A0A1"/>
    </person>
    <person id="p227" type="walker" depart="140.85" departPos="random">
        <walk edges="A3A4 A2A3 A1A2 A0A1 B0A0"/>
    </person>
    <person id="p228" type="walker" depart="141.64" departPos="random">
        <walk edges="B1B2 B1C1 C1D1 D0D1"/>
    </person>
    <person id="p229" type="walker" depart="143.26" departPos="random">
        <walk edges="C3D3 D3D4 D4E4"/>
    </person>
    <person id="p230" type="walker" depart="143.87" departPos="random">
        <walk edges="C0bottom2 B0C0 bottom1B0"/>
    </person>
    <person id="p231" type="walker" depart="144.41" departPos="random">
        <walk edges="A3A2 A2B2 B1B2 C1B1 D1C1 D0D1 bottom3D0"/>
    </person>
    <person id="p232" type="walker" depart="145.23" departPos="random">
        <walk edges="B2B1 B1C1 C1D1 D0D1"/>
    </person>
    <person id="p233" type="walker" depart="146.92" departPos="random">
        <walk edges="D1E1 D0D1 E0D0"/>
    </person>
    <person id="p234" type="walker" depart="147.13" departPos="random">
        <walk edges="D1D0 D1E1 E1E2"/>
    </person>
    <person id="p235" type="walker" depart="147.56" departPos="random">
        <walk edges="A1B1 C1B1 D1C1"/>
    </person>
    <person id="p236" type="walker" depart="148.05" departPos="random">
        <walk edges="D0C0 D0D1 D1D2 D2D3 D3D4"/>
    </person>
    <person id="p237" type="walker" depart="148.13" departPos="random">
        <walk edges="A3A2 A2B2 B1B2 C1B1 D1C1 E1D1"/>
    </person>
    <person id="p238" type="walker" depart="148.51" departPos="random">
        <walk edges="A2A3 A1A2"/>
    </person>
    <person id="p239" type="walker" depart="148.72" departPos="random">
        <walk edges="A1B1 B1B2 B2B3 B3C3 C4C3 top2C4"/>
    </person>
    <person id="p240" type="walker" depart="149.62" departPos="random">
        <walk edges="A1B1 B1B2 B2B3 B3C3 D3C3"/>
    </person>
    <person id="p241" type="walker" depart="150.46" departPos="random">
        <walk edges="B1B2 B2C2 C2D2 D2E2"/>
    </person>
    <person id="p242" type="walker" depart="150.69" departPos="random">
        <walk edges="E2D2 E2E1 E0E1"/>
    </person>
    <person id="p243" type="walker" depart="150.87" departPos="random">
        <walk edges="D1C1 E1D1 E1E2"/>
    </person>
    <person id="p244" type="walker" depart="151.31" departPos="random">
        <walk edges="A0A1 A1B1"/>
    </person>
    <person id="p245" type="walker" depart="151.67" departPos="random">
        <walk edges="B2A2 B2B3 C3B3 C3C4"/>
    </person>
    <person id="p246" type="walker" depart="151.95" departPos="random">
        <walk edges="E2right2 D2E2 C2D2 B2C2 B1B2 A1B1 A1A0 A0left0"/>
    </person>
    <person id="p247" type="walker" depart="152.46" departPos="random">
        <walk edges="B1A1 C1B1 D1C1 D0D1 D0E0"/>
    </person>
    <person id="p248" type="walker" depart="153.33" departPos="random">
        <walk edges="B4C4 B4B3 A3B3 A2A3"/>
    </person>
    <person id="p249" type="walker" depart="155.08" departPos="random">
        <walk edges="B3B2 B2B1 A1B1 A0A1 A0left0"/>
    </person>
    <person id="p250" type="walker" depart="155.49" departPos="random">
        <walk edges="A0B0 bottom0A0"/>
    </person>
    <person id="p251" type="walker" depart="155.72" departPos="random">
        <walk edges="B4B3 B3C3 C2C3 D2C2 D1D2 D1E1 E1E0"/>
    </person>
    <person id="p252" type="walker" depart="155.77" departPos="random">
        <walk edges="B2B1 B2C2 D2C2 E2D2"/>
    </person>
    <person id="p253" type="walker" depart="156.21" departPos="random">
        <walk edges="left0A0 A0bottom0"/>
    </person>
    <person id="p254" type="walker" depart="156.69" departPos="random">
        <walk edges="D3C3 B3C3 A3B3 left3A3"/>
    </person>
    <person id="p255" type="walker" depart="156.69" departPos="random">
        <walk edges="E3D3 C3D3 B3C3 A3B3"/>
    </person>
    <person id="p256" type="walker" depart="156.95" departPos="random">
        <walk edges="E1right1 E1E2 E2E3"/>
    </person>
    <person id="p257" type="walker" depart="159.92" departPos="random">
        <walk edges="A4top0 A4B4 B4C4 C4D4 D4E4"/>
    </person>
    <person id="p258" type="walker" depart="160.46" departPos="random">
        <walk edges="D3D4 D2D3 D1D2 C1D1 B1C1 B0B1 B0bottom1"/>
    </person>
    <person id="p259" type="walker" depart="163.33" departPos="random">
        <walk edges="E4right4 E4E3 E3E2 D2E2 D1D2 D0D1 C0D0 bottom2C0"/>
    </person>
    <person id="p260" type="walker" depart="164.26" departPos="random">
        <walk edges="A2A1 A3A2 A4A3 B4A4 C4B4"/>
    </person>
    <person id="p261" type="walker" depart="164.59" departPos="random">
        <walk edges="D2D3 D1D2 C1D1 B1C1 A1B1 A0A1"/>
    </person>
    <person id="p262" type="walker" depart="165.82" departPos="random">
        <walk edges="D0E0 E0E1 E1E2 right2E2"/>
    </person>
    <person id="p263" type="walker" depart="166.49" departPos="random">
        <walk edges="B4top1 C4B4 C4top2"/>
    </person>
    <person id="p264" type="walker" depart="168.44" departPos="random">
        <walk edges="right2E2 E1E2 E0E1 bottom4E0"/>
    </person>
    <person id="p265" type="walker" depart="169.46" departPos="random">
        <walk edges="right4E4 D4E4 C4D4 C3C4 B3C3 B2B3 A2B2"/>
    </person>
    <person id="p266" type="walker" depart="171.38" departPos="random">
        <walk edges="top4E4 E4D4 D4C4 C4B4 B4top1"/>
    </person>
    <person id="p267" type="walker" depart="171.82" departPos="random">
        <walk edges="C0bottom2 B0C0"/>
    </person>
    <person id="p268" type="walker" depart="171.82" departPos="random">
        <walk edges="E4D4 D3D4 D2D3"/>
    </person>
    <person id="p269" type="walker" depart="172.26" departPos="random">
        <walk edges="C3D3 C3C4 C4top2"/>
    </person>
    <person id="p270" type="walker" depart="172.54" departPos="random">
        <walk edges="D0D1 D2D1"/>
    </person>
    <person id="p271" type="walker" depart="173.41" departPos="random">
        <walk edges="A4left4 B4A4 C4B4 D4C4 D3D4 E3D3 E2E3 E1E2"/>
    </person>
    <person id="p272" type="walker" depart="173.64" departPos="random">
        <walk edges="B2C2 B2B1 B1B0 A0B0 A0bottom0"/>
    </person>
    <person id="p273" type="walker" depart="173.67" departPos="random">
        <walk edges="right4E4 D4E4 C4D4 C3C4 B3C3 B2B3 B2A2 A2left2"/>
    </person>
    <person id="p274" type="walker" depart="173.72" departPos="random">
        <walk edges="E4D4 E4E3 E3D3"/>
    </person>
    <person id="p275" type="walker" depart="173.87" departPos="random">
        <walk edges="C2D2 D3D2"/>
    </person>
    <person id="p276" type="walker" depart="174.36" departPos="random">
        <walk edges="B2A2 B2B1 B1B0"/>
    </person>
    <person id="p277" type="walker" depart="176.10" departPos="random">
        <walk edges="left1A1 B1A1 C1B1 D1C1 E1D1 E2E1"/>
    </person>
    <person id="p278" type="walker" depart="176.33" departPos="random">
        <walk edges="E3D3 D3C3 C3C4"/>
    </person>
    <person id="p279" type="walker" depart="177.31" departPos="random">
        <walk edges="A1A0 A2A1 B2A2 C2B2 C2C3 C3D3 E3D3"/>
    </person>
    <person id="p280" type="walker" depart="179.41" departPos="random">
        <walk edges="top0A4 A4B4 B4C4"/>
    </person>
</routes>
