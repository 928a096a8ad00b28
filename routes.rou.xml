<?xml version="1.0" encoding="UTF-8"?>

<!-- generated on 2026-12-12 10:24:59.724097 by Eclipse SUMO __main__.py v1.28.0
<configuration>
    <net-file value="/tmp/pytest-of-root/pytest-9/town-cache0/towns/town01_grid_0c5264547428/town.net.xml"/>
    <additional-files value="/tmp/ru-sidecar-sumo-01plea8n/vtypes.add.xml"/>
    <output-trip-file value="/tmp/ru-sidecar-sumo-01plea8n/pedestrians.trips.xml"/>
    <persons value="True"/>
    <prefix value="p"/>
    <trip-attributes value="type=&quot;walker&quot; departPos=&quot;random&quot;"/>
    <seed value="10044386557"/>
    <min-distance value="60.0"/>
    <max-distance value="600.0"/>
    <end value="96.4"/>
    <insertion-density value="122.5"/>
    <random-depart value="True"/>
</configuration>
-->

<!-- generated on 2026-12-12T10:24:59.707754+00:00 by Eclipse SUMO duarouter 1.28.0
<duarouterConfiguration xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/duarouterConfiguration.xsd">

    <input>
        <net-file value="/tmp/pytest-of-root/pytest-9/town-cache0/towns/town01_grid_0c5264547428/town.net.xml"/>
        <additional-files value="/tmp/ru-sidecar-sumo-01plea8n/vtypes.add.xml"/>
        <route-files value="/tmp/ru-sidecar-sumo-01plea8n/pedestrians.trips.xml"/>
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
    <person id="p0" type="walker" depart="2.70" departPos="random">
        <walk edges="A1left1 B1A1"/>
    </person>
    <person id="p1" type="walker" depart="3.88" departPos="random">
        <walk edges="C2C1 C3C2 C3B3 B3A3 A3A4 A4top0"/>
    </person>
    <person id="p2" type="walker" depart="5.00" departPos="random">
        <walk edges="bottom2C0 D0C0 D0D1 D1E1 E1E2 E2right2"/>
    </person>
    <person id="p3" type="walker" depart="5.51" departPos="random">
        <walk edges="right0E0 E0D0"/>
    </person>
    <person id="p4" type="walker" depart="6.43" departPos="random">
        <walk edges="B2B3 B1B2"/>
    </person>
    <person id="p5" type="walker" depart="7.13" departPos="random">
        <walk edges="E3right3 D3E3 C3D3 B3C3 B2B3"/>
    </person>
    <person id="p6" type="walker" depart="11.00" departPos="random">
        <walk edges="A1B1 B1B0 B0bottom1"/>
    </person>
    <person id="p7" type="walker" depart="11.57" departPos="random">
        <walk edges="E2right2 E2E3 E3E4 top4E4"/>
    </person>
    <person id="p8" type="walker" depart="12.30" departPos="random">
        <walk edges="A4A3 A3B3 B2B3 C2B2 C1C2 D1C1"/>
    </person>
    <person id="p9" type="walker" depart="12.70" departPos="random">
        <walk edges="B1B2 B2B3 B3B4 B4C4 D4C4 E4D4 E4top4"/>
    </person>
    <person id="p10" type="walker" depart="14.05" departPos="random">
        <walk edges="C1B1 D1C1 D0D1 D0E0 E0bottom4"/>
    </person>
    <person id="p11" type="walker" depart="16.02" departPos="random">
        <walk edges="top4E4 E4E3"/>
    </person>
    <person id="p12" type="walker" depart="16.16" departPos="random">
        <walk edges="A2A3 A2B2 B1B2 B1C1 C1C0"/>
    </person>
    <person id="p13" type="walker" depart="20.21" departPos="random">
        <walk edges="B3B2 B3C3 D3C3 D4D3"/>
    </person>
    <person id="p14" type="walker" depart="24.16" departPos="random">
        <walk edges="A2A3 A2B2 B1B2 B0B1 bottom1B0"/>
    </person>
    <person id="p15" type="walker" depart="24.89" departPos="random">
        <walk edges="D3C3 C3C2 B2C2 B1B2 A1B1 A1A0"/>
    </person>
    <person id="p16" type="walker" depart="25.13" departPos="random">
        <walk edges="B0A0 B0B1 C1B1 C1C2 C2D2 E2D2"/>
    </person>
    <person id="p17" type="walker" depart="26.20" departPos="random">
        <walk edges="C4C3 C2C3 C1C2 D1C1 D1D0"/>
    </person>
    <person id="p18" type="walker" depart="26.98" departPos="random">
        <walk edges="right3E3 E4E3 top4E4"/>
    </person>
    <person id="p19" type="walker" depart="27.38" departPos="random">
        <walk edges="B3A3 B3B2 B1B2 B0B1 B0C0"/>
    </person>
    <person id="p20" type="walker" depart="29.92" departPos="random">
        <walk edges="B1C1 A1B1 A1A0"/>
    </person>
    <person id="p21" type="walker" depart="30.85" departPos="random">
        <walk edges="B4A4 A4A3 A3A2"/>
    </person>
    <person id="p22" type="walker" depart="31.27" departPos="random">
        <walk edges="D4D3 C3D3 B3C3 B2B3 B2A2"/>
    </person>
    <person id="p23" type="walker" depart="31.67" departPos="random">
        <walk edges="B4A4 C4B4 D4C4 D3D4 D2D3 E2D2 E2right2"/>
    </person>
    <person id="p24" type="walker" depart="32.14" departPos="random">
        <walk edges="right2E2 E2E1 D1E1 D0D1 C0D0 bottom2C0"/>
    </person>
    <person id="p25" type="walker" depart="33.81" departPos="random">
        <walk edges="E3E4 E2E3 D2E2 D1D2"/>
    </person>
    <person id="p26" type="walker" depart="34.20" departPos="random">
        <walk edges="B1B2 B3B2 B3A3"/>
    </person>
    <person id="p27" type="walker" depart="34.51" departPos="random">
        <walk edges="C4top2 C4D4 D3D4 D2D3 D2E2"/>
    </person>
    <person id="p28" type="walker" depart="36.84" departPos="random">
        <walk edges="left0A0 B0A0 B0B1 B1C1 C1C2 C2D2 D2E2"/>
    </person>
    <person id="p29" type="walker" depart="37.42" departPos="random">
        <walk edges="left2A2 A2B2 B1B2 C1B1 C1D1 D1D0"/>
    </person>
    <person id="p30" type="walker" depart="41.59" departPos="random">
        <walk edges="C4B4 top2C4"/>
    </person>
    <person id="p31" type="walker" depart="42.67" departPos="random">
        <walk edges="C4top2 C4B4 A4B4 A3A4"/>
    </person>
    <person id="p32" type="walker" depart="43.53" departPos="random">
        <walk edges="E1E2 E2D2 D2C2 C2C3 C3B3 B3A3 A4A3"/>
    </person>
    <person id="p33" type="walker" depart="44.35" departPos="random">
        <walk edges="bottom4E0 E0E1 E1E2 E2E3 E3right3"/>
    </person>
    <person id="p34" type="walker" depart="44.76" departPos="random">
        <walk edges="D4D3 D3D2 C2D2 C1C2 B1C1 A1B1 left1A1"/>
    </person>
    <person id="p35" type="walker" depart="46.07" departPos="random">
        <walk edges="B2A2 C2B2 D2C2 E2D2 E1E2 right1E1"/>
    </person>
    <person id="p36" type="walker" depart="46.85" departPos="random">
        <walk edges="C1C2 C1B1 A1B1 A1A0"/>
    </person>
    <person id="p37" type="walker" depart="48.51" departPos="random">
        <walk edges="right4E4 E4E3 D3E3 D2D3 C2D2 C1C2"/>
    </person>
    <person id="p38" type="walker" depart="48.73" departPos="random">
        <walk edges="D1D0 D2D1 D3D2 D4D3 top3D4"/>
    </person>
    <person id="p39" type="walker" depart="49.31" departPos="random">
        <walk edges="D2D1 D2C2 C2B2"/>
    </person>
    <person id="p40" type="walker" depart="54.49" departPos="random">
        <walk edges="A4top0 A3A4 left3A3"/>
    </person>
    <person id="p41" type="walker" depart="57.34" departPos="random">
        <walk edges="B4A4 B4B3 B2B3 B1B2 B0B1 C0B0 C0D0"/>
    </person>
    <person id="p42" type="walker" depart="59.74" departPos="random">
        <walk edges="A2A3 B3A3 C3B3 C3C4"/>
    </person>
    <person id="p43" type="walker" depart="68.81" departPos="random">
        <walk edges="D2D3 D3C3 C3B3 B3B4"/>
    </person>
    <person id="p44" type="walker" depart="69.30" departPos="random">
        <walk edges="C2C1 C3C2 C4C3 C4B4 B4A4"/>
    </person>
    <person id="p45" type="walker" depart="71.71" departPos="random">
        <walk edges="B3A3 B3B2 B2B1 B1B0 B0A0"/>
    </person>
    <person id="p46" type="walker" depart="75.27" departPos="random">
        <walk edges="A1A0 A2A1 A3A2 A4A3 B4A4 C4B4"/>
    </person>
    <person id="p47" type="walker" depart="76.25" departPos="random">
        <walk edges="C0C1 D1C1 D1D2 D2E2 right2E2"/>
    </person>
    <person id="p48" type="walker" depart="77.47" departPos="random">
        <walk edges="left0A0 A0A1 A1A2 A2B2 B3B2 B4B3 B4top1"/>
    </person>
    <person id="p49" type="walker" depart="77.70" departPos="random">
        <walk edges="top0A4 A3A4 A2A3 B2A2 B1B2 C1B1 C1D1 D1D0"/>
    </person>
    <person id="p50" type="walker" depart="79.10" departPos="random">
        <walk edges="D3D4 D2D3 D2D1"/>
    </person>
    <person id="p51" type="walker" depart="81.43" departPos="random">
        <walk edges="C2C1 C3C2 C4C3 C4B4 B4A4"/>
    </person>
    <person id="p52" type="walker" depart="82.07" departPos="random">
        <walk edges="E0D0 D1D0 D2D1 D3D2 D3C3"/>
    </person>
    <person id="p53" type="walker" depart="84.19" departPos="random">
        <walk edges="E0D0 D1D0 D1C1 C1B1"/>
    </person>
    <person id="p54" type="walker" depart="86.51" departPos="random">
        <walk edges="C4top2 C3C4 C2C3 C1C2 D1C1 D0D1 bottom3D0"/>
    </person>
    <person id="p55" type="walker" depart="88.63" departPos="random">
        <walk edges="C1C0 C2C1 B2C2"/>
    </person>
    <person id="p56" type="walker" depart="88.98" departPos="random">
        <walk edges="B4top1 B3B4 B2B3 B1B2 B0B1"/>
    </person>
    <person id="p57" type="walker" depart="89.10" departPos="random">
        <walk edges="B1C1 B1B2 B2B3 B3A3"/>
    </person>
    <person id="p58" type="walker" depart="90.26" departPos="random">
        <walk edges="B4top1 C4B4 C4top2"/>
    </person>
    <person id="p59" type="walker" depart="93.32" departPos="random">
        <walk edges="B3A3 C3B3 D3C3 D2D3"/>
    </person>
    <person id="p60" type="walker" depart="94.01" departPos="random">
        <walk edges="A4B4 B4B3 B3B2"/>
    </person>
    <person id="p61" type="walker" depart="94.81" departPos="random">
        <walk edges="C0D0 C0C1 C2C1 B2C2"/>
    </person>
</routes>
