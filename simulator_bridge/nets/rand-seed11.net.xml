<?xml version="1.0" encoding="UTF-8"?>

<!-- generated on 2026-12-18T19:05:01.727484+00:00 by Eclipse SUMO netgenerate 1.28.0
<netgenerateConfiguration xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/netgenerateConfiguration.xsd">

    <random_network>
        <rand value="true"/>
        <rand.iterations value="25"/>
        <rand.max-distance value="160"/>
        <rand.min-distance value="80"/>
    </random_network>

    <output>
        <output-file value="rand-seed11.net.xml"/>
    </output>

    <building_defaults>
        <default.lanenumber value="1"/>
        <default.speed value="13.89"/>
    </building_defaults>

    <junctions>
        <no-turnarounds value="true"/>
    </junctions>

    <random_number>
        <seed value="11"/>
    </random_number>

</netgenerateConfiguration>
-->

<net version="1.20" junctionCornerDetail="5" limitTurnSpeed="5.50" xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/net_file.xsd">

    <location netOffset="291.96,350.54" convBoundary="0.00,0.00,620.84,630.97" origBoundary="-291.96,-350.54,328.88,280.42" projParameter="!"/>

    <edge id=":1_0" function="internal">
        <lane id=":1_0_0" index="0" speed="13.89" length="15.09" shape="301.01,356.44 297.51,354.94 293.87,353.75 290.17,353.16 286.49,353.47"/>
    </edge>
    <edge id=":1_1" function="internal">
        <lane id=":1_1_0" index="0" speed="10.32" length="20.45" shape="301.01,356.44 296.41,353.53 293.50,349.76 292.29,345.16 292.77,339.70"/>
    </edge>
    <edge id=":1_2" function="internal">
        <lane id=":1_2_0" index="0" speed="7.39" length="18.13" shape="301.01,356.44 296.22,353.49 294.60,350.49 296.14,347.43 300.86,344.31"/>
    </edge>
    <edge id=":1_3" function="internal">
        <lane id=":1_3_0" index="0" speed="5.54" length="9.51" shape="302.29,347.17 299.81,348.81 298.99,350.41 299.84,351.99 302.35,353.53"/>
    </edge>
    <edge id=":1_4" function="internal">
        <lane id=":1_4_0" index="0" speed="13.89" length="17.05" shape="302.29,347.17 298.62,348.93 294.54,350.73 290.38,352.32 286.49,353.47"/>
    </edge>
    <edge id=":1_5" function="internal">
        <lane id=":1_5_0" index="0" speed="7.38" length="5.66" shape="302.29,347.17 296.96,349.07"/>
    </edge>
    <edge id=":1_12" function="internal">
        <lane id=":1_12_0" index="0" speed="7.38" length="12.50" shape="296.96,349.07 293.59,348.46 292.20,345.33 292.77,339.70"/>
    </edge>
    <edge id=":1_6" function="internal">
        <lane id=":1_6_0" index="0" speed="5.53" length="9.48" shape="295.89,340.41 295.59,343.35 296.32,344.98 298.08,345.30 300.86,344.31"/>
    </edge>
    <edge id=":1_7" function="internal">
        <lane id=":1_7_0" index="0" speed="9.19" length="16.03" shape="295.89,340.41 295.51,344.68 296.46,348.30 298.74,351.25 302.35,353.53"/>
    </edge>
    <edge id=":1_8" function="internal">
        <lane id=":1_8_0" index="0" speed="10.64" length="16.93" shape="295.89,340.41 294.33,345.52 292.24,349.40 289.63,352.05 286.49,353.47"/>
    </edge>
    <edge id=":1_9" function="internal">
        <lane id=":1_9_0" index="0" speed="9.50" length="13.36" shape="285.75,350.36 288.02,349.26 289.94,347.12 291.53,343.93 292.77,339.70"/>
    </edge>
    <edge id=":1_10" function="internal">
        <lane id=":1_10_0" index="0" speed="13.89" length="16.31" shape="285.75,350.36 289.54,349.24 293.46,347.74 297.30,346.03 300.86,344.31"/>
    </edge>
    <edge id=":1_11" function="internal">
        <lane id=":1_11_0" index="0" speed="13.89" length="3.30" shape="285.75,350.36 289.05,350.13"/>
    </edge>
    <edge id=":1_13" function="internal">
        <lane id=":1_13_0" index="0" speed="13.89" length="13.82" shape="289.05,350.13 289.76,350.08 294.17,350.74 298.52,352.00 302.35,353.53"/>
    </edge>
    <edge id=":102_0" function="internal">
        <lane id=":102_0_0" index="0" speed="13.89" length="15.40" shape="51.08,412.41 44.73,398.38"/>
    </edge>
    <edge id=":102_1" function="internal">
        <lane id=":102_1_0" index="0" speed="9.76" length="3.91" shape="51.08,412.41 50.06,409.09 50.09,408.65"/>
    </edge>
    <edge id=":102_6" function="internal">
        <lane id=":102_6_0" index="0" speed="9.76" length="11.56" shape="50.09,408.65 50.30,405.64 51.80,402.04 54.55,398.30"/>
    </edge>
    <edge id=":102_2" function="internal">
        <lane id=":102_2_0" index="0" speed="8.53" length="11.63" shape="56.94,400.43 54.76,403.33 53.53,406.05 53.26,408.59 53.94,410.95"/>
    </edge>
    <edge id=":102_3" function="internal">
        <lane id=":102_3_0" index="0" speed="7.44" length="16.32" shape="56.94,400.43 53.28,403.57 50.02,404.27 47.17,402.54 44.73,398.38"/>
    </edge>
    <edge id=":102_4" function="internal">
        <lane id=":102_4_0" index="0" speed="5.75" length="9.17" shape="47.69,397.15 49.06,399.49 50.66,400.46 52.49,400.07 54.55,398.30"/>
    </edge>
    <edge id=":102_5" function="internal">
        <lane id=":102_5_0" index="0" speed="13.89" length="15.15" shape="47.69,397.15 53.94,410.95"/>
    </edge>
    <edge id=":109_0" function="internal">
        <lane id=":109_0_0" index="0" speed="13.89" length="14.44" shape="118.87,545.51 112.39,532.61"/>
    </edge>
    <edge id=":109_1" function="internal">
        <lane id=":109_1_0" index="0" speed="7.74" length="4.17" shape="118.87,545.51 117.57,541.55"/>
    </edge>
    <edge id=":109_6" function="internal">
        <lane id=":109_6_0" index="0" speed="7.74" length="10.68" shape="117.57,541.55 117.96,538.32 120.04,535.81 123.81,534.04"/>
    </edge>
    <edge id=":109_2" function="internal">
        <lane id=":109_2_0" index="0" speed="6.18" length="9.05" shape="124.75,537.10 122.45,538.18 121.18,539.71 120.94,541.68 121.73,544.09"/>
    </edge>
    <edge id=":109_3" function="internal">
        <lane id=":109_3_0" index="0" speed="8.64" length="14.47" shape="124.75,537.10 120.71,537.82 117.30,537.31 114.53,535.57 112.39,532.61"/>
    </edge>
    <edge id=":109_4" function="internal">
        <lane id=":109_4_0" index="0" speed="7.25" length="9.95" shape="115.24,531.16 116.68,533.12 118.60,534.26 120.97,534.56 123.81,534.04"/>
    </edge>
    <edge id=":109_5" function="internal">
        <lane id=":109_5_0" index="0" speed="13.89" length="14.47" shape="115.24,531.16 121.73,544.09"/>
    </edge>
    <edge id=":117_0" function="internal">
        <lane id=":117_0_0" index="0" speed="6.09" length="9.36" shape="517.07,-0.64 519.71,-0.24 521.35,0.92 522.00,2.82 521.64,5.47"/>
    </edge>
    <edge id=":117_1" function="internal">
        <lane id=":117_1_0" index="0" speed="3.91" length="3.12" shape="518.56,4.59 518.68,3.71 518.46,3.08 517.92,2.69 517.04,2.56"/>
    </edge>
    <edge id=":125_0" function="internal">
        <lane id=":125_0_0" index="0" speed="7.26" length="2.84" shape="522.99,261.20 523.27,261.99 523.38,262.56 523.34,263.14 523.17,263.96"/>
    </edge>
    <edge id=":125_1" function="internal">
        <lane id=":125_1_0" index="0" speed="13.89" length="0.95" shape="520.05,263.24 520.11,262.97 520.12,262.77 520.09,262.58 519.99,262.32"/>
    </edge>
    <edge id=":138_0" function="internal">
        <lane id=":138_0_0" index="0" speed="6.09" length="9.38" shape="515.39,474.02 515.55,476.70 514.76,478.55 513.03,479.57 510.36,479.77"/>
    </edge>
    <edge id=":138_1" function="internal">
        <lane id=":138_1_0" index="0" speed="3.91" length="3.13" shape="510.58,476.58 511.47,476.51 512.04,476.17 512.31,475.55 512.25,474.66"/>
    </edge>
    <edge id=":18_0" function="internal">
        <lane id=":18_0_0" index="0" speed="5.70" length="9.46" shape="331.24,210.59 328.98,208.96 327.15,208.79 325.73,210.07 324.74,212.82"/>
    </edge>
    <edge id=":18_1" function="internal">
        <lane id=":18_1_0" index="0" speed="10.24" length="15.76" shape="331.24,210.59 327.98,208.17 324.46,206.90 320.68,206.77 316.63,207.78"/>
    </edge>
    <edge id=":18_2" function="internal">
        <lane id=":18_2_0" index="0" speed="13.89" length="19.35" shape="331.24,210.59 327.96,207.61 323.97,204.21 319.89,200.91 316.37,198.23"/>
    </edge>
    <edge id=":18_3" function="internal">
        <lane id=":18_3_0" index="0" speed="13.89" length="19.79" shape="318.24,195.64 321.82,198.36 326.01,201.76 330.12,205.26 333.45,208.28"/>
    </edge>
    <edge id=":18_4" function="internal">
        <lane id=":18_4_0" index="0" speed="11.10" length="5.60" shape="318.24,195.64 321.99,199.13 322.23,199.54"/>
    </edge>
    <edge id=":18_5" function="internal">
        <lane id=":18_5_0" index="0" speed="7.39" length="5.36" shape="318.24,195.64 322.07,199.23 322.10,199.34"/>
    </edge>
    <edge id=":18_12" function="internal">
        <lane id=":18_12_0" index="0" speed="11.10" length="13.95" shape="322.23,199.54 324.33,203.15 325.24,207.72 324.74,212.82"/>
    </edge>
    <edge id=":18_13" function="internal">
        <lane id=":18_13_0" index="0" speed="7.39" length="11.89" shape="322.10,199.34 323.08,202.46 321.26,205.30 316.63,207.78"/>
    </edge>
    <edge id=":18_6" function="internal">
        <lane id=":18_6_0" index="0" speed="5.61" length="9.31" shape="315.50,204.78 318.00,203.45 318.98,201.91 318.43,200.17 316.37,198.23"/>
    </edge>
    <edge id=":18_7" function="internal">
        <lane id=":18_7_0" index="0" speed="11.31" length="19.37" shape="315.50,204.78 320.46,203.55 325.11,203.72 329.44,205.29 333.45,208.28"/>
    </edge>
    <edge id=":18_8" function="internal">
        <lane id=":18_8_0" index="0" speed="7.39" length="17.26" shape="315.50,204.78 320.61,203.57 323.85,204.51 325.23,207.59 324.74,212.82"/>
    </edge>
    <edge id=":18_9" function="internal">
        <lane id=":18_9_0" index="0" speed="5.61" length="9.31" shape="321.62,212.11 321.88,209.29 321.14,207.63 319.39,207.12 316.63,207.78"/>
    </edge>
    <edge id=":18_10" function="internal">
        <lane id=":18_10_0" index="0" speed="10.02" length="15.80" shape="321.62,212.11 322.02,207.99 321.28,204.30 319.40,201.05 316.37,198.23"/>
    </edge>
    <edge id=":18_11" function="internal">
        <lane id=":18_11_0" index="0" speed="7.44" length="17.13" shape="321.62,212.11 323.41,207.20 325.98,204.92 329.33,205.28 333.45,208.28"/>
    </edge>
    <edge id=":2_0" function="internal">
        <lane id=":2_0_0" index="0" speed="7.14" length="8.22" shape="383.55,390.96 381.52,391.42 379.90,392.43 378.67,393.98 377.86,396.08"/>
    </edge>
    <edge id=":2_1" function="internal">
        <lane id=":2_1_0" index="0" speed="13.89" length="12.26" shape="383.55,390.96 380.24,391.09 377.45,390.81 374.74,390.06 371.67,388.78"/>
    </edge>
    <edge id=":2_2" function="internal">
        <lane id=":2_2_0" index="0" speed="13.89" length="10.65" shape="373.00,385.87 375.83,387.11 377.98,387.76 380.22,387.95 383.29,387.78"/>
    </edge>
    <edge id=":2_3" function="internal">
        <lane id=":2_3_0" index="0" speed="8.05" length="3.48" shape="373.00,385.87 375.82,387.66 375.91,387.78"/>
    </edge>
    <edge id=":2_6" function="internal">
        <lane id=":2_6_0" index="0" speed="8.05" length="8.97" shape="375.91,387.78 377.57,389.96 378.25,392.77 377.86,396.08"/>
    </edge>
    <edge id=":2_4" function="internal">
        <lane id=":2_4_0" index="0" speed="6.55" length="7.92" shape="374.76,395.28 375.01,393.17 374.58,391.38 373.46,389.92 371.67,388.78"/>
    </edge>
    <edge id=":2_5" function="internal">
        <lane id=":2_5_0" index="0" speed="8.57" length="12.20" shape="374.76,395.28 375.97,392.21 377.79,389.93 380.23,388.46 383.29,387.78"/>
    </edge>
    <edge id=":21_0" function="internal">
        <lane id=":21_0_0" index="0" speed="5.48" length="9.67" shape="153.97,299.72 153.37,296.71 152.21,295.39 150.48,295.75 148.19,297.80"/>
    </edge>
    <edge id=":21_1" function="internal">
        <lane id=":21_1_0" index="0" speed="8.81" length="16.19" shape="153.97,299.72 153.01,295.35 150.96,292.21 147.82,290.31 143.58,289.64"/>
    </edge>
    <edge id=":21_2" function="internal">
        <lane id=":21_2_0" index="0" speed="13.89" length="19.78" shape="153.97,299.72 153.35,295.27 152.23,289.98 150.76,284.79 149.14,280.61"/>
    </edge>
    <edge id=":21_3" function="internal">
        <lane id=":21_3_0" index="0" speed="13.89" length="20.97" shape="152.01,279.20 153.69,283.56 155.26,289.14 156.49,294.82 157.16,299.46"/>
    </edge>
    <edge id=":21_4" function="internal">
        <lane id=":21_4_0" index="0" speed="11.19" length="5.88" shape="152.01,279.20 153.47,283.82 153.43,284.86"/>
    </edge>
    <edge id=":21_5" function="internal">
        <lane id=":21_5_0" index="0" speed="7.70" length="5.19" shape="152.01,279.20 153.43,283.82 153.34,284.16"/>
    </edge>
    <edge id=":21_12" function="internal">
        <lane id=":21_12_0" index="0" speed="11.19" length="14.34" shape="153.43,284.86 153.32,288.46 151.56,293.12 148.19,297.80"/>
    </edge>
    <edge id=":21_13" function="internal">
        <lane id=":21_13_0" index="0" speed="7.70" length="12.54" shape="153.34,284.16 152.50,287.10 149.21,289.04 143.58,289.64"/>
    </edge>
    <edge id=":21_6" function="internal">
        <lane id=":21_6_0" index="0" speed="6.08" length="10.52" shape="143.62,286.44 147.12,286.11 149.21,285.03 149.88,283.19 149.14,280.61"/>
    </edge>
    <edge id=":21_7" function="internal">
        <lane id=":21_7_0" index="0" speed="9.97" length="21.01" shape="143.62,286.44 149.14,287.30 153.24,289.76 155.92,293.81 157.16,299.46"/>
    </edge>
    <edge id=":21_8" function="internal">
        <lane id=":21_8_0" index="0" speed="7.44" length="18.77" shape="143.62,286.44 149.35,287.21 152.03,289.36 151.64,292.89 148.19,297.80"/>
    </edge>
    <edge id=":21_9" function="internal">
        <lane id=":21_9_0" index="0" speed="5.58" length="9.84" shape="145.80,295.67 147.65,293.06 147.89,291.19 146.54,290.05 143.58,289.64"/>
    </edge>
    <edge id=":21_10" function="internal">
        <lane id=":21_10_0" index="0" speed="10.13" length="16.43" shape="145.80,295.67 148.60,291.81 150.09,288.02 150.27,284.28 149.14,280.61"/>
    </edge>
    <edge id=":21_11" function="internal">
        <lane id=":21_11_0" index="0" speed="7.41" length="19.00" shape="145.80,295.67 150.30,291.64 153.69,290.93 155.98,293.54 157.16,299.46"/>
    </edge>
    <edge id=":27_0" function="internal">
        <lane id=":27_0_0" index="0" speed="13.89" length="14.55" shape="246.64,500.00 232.68,504.09"/>
    </edge>
    <edge id=":27_1" function="internal">
        <lane id=":27_1_0" index="0" speed="9.26" length="3.51" shape="246.64,500.00 243.16,500.38"/>
    </edge>
    <edge id=":27_6" function="internal">
        <lane id=":27_6_0" index="0" speed="9.26" length="11.26" shape="243.16,500.38 239.93,499.52 236.96,497.43 234.25,494.10"/>
    </edge>
    <edge id=":27_2" function="internal">
        <lane id=":27_2_0" index="0" speed="7.96" length="10.71" shape="236.93,492.35 238.94,494.86 241.09,496.46 243.37,497.14 245.79,496.91"/>
    </edge>
    <edge id=":27_3" function="internal">
        <lane id=":27_3_0" index="0" speed="7.59" length="15.39" shape="236.93,492.35 238.80,496.35 238.71,499.63 236.67,502.21 232.68,504.09"/>
    </edge>
    <edge id=":27_4" function="internal">
        <lane id=":27_4_0" index="0" speed="5.98" length="9.08" shape="231.75,501.03 234.10,499.92 235.30,498.40 235.35,496.46 234.25,494.10"/>
    </edge>
    <edge id=":27_5" function="internal">
        <lane id=":27_5_0" index="0" speed="13.89" length="14.64" shape="231.75,501.03 245.79,496.91"/>
    </edge>
    <edge id=":30_0" function="internal">
        <lane id=":30_0_0" index="0" speed="5.48" length="9.73" shape="481.95,160.64 480.55,157.86 479.07,156.91 477.54,157.76 475.94,160.42"/>
    </edge>
    <edge id=":30_1" function="internal">
        <lane id=":30_1_0" index="0" speed="13.89" length="17.27" shape="481.95,160.64 480.59,156.71 479.40,152.27 478.80,147.82 479.18,143.82"/>
    </edge>
    <edge id=":30_2" function="internal">
        <lane id=":30_2_0" index="0" speed="13.89" length="15.31" shape="482.26,144.69 481.86,148.38 482.44,152.15 483.60,155.90 484.95,159.52"/>
    </edge>
    <edge id=":30_3" function="internal">
        <lane id=":30_3_0" index="0" speed="13.89" length="16.97" shape="482.26,144.69 480.99,148.54 479.37,152.65 477.61,156.72 475.94,160.42"/>
    </edge>
    <edge id=":30_4" function="internal">
        <lane id=":30_4_0" index="0" speed="13.89" length="16.49" shape="473.03,159.09 474.67,155.46 476.37,151.55 477.94,147.59 479.18,143.82"/>
    </edge>
    <edge id=":30_5" function="internal">
        <lane id=":30_5_0" index="0" speed="7.42" length="5.86" shape="473.03,159.09 476.04,154.07"/>
    </edge>
    <edge id=":30_6" function="internal">
        <lane id=":30_6_0" index="0" speed="7.42" length="13.43" shape="476.04,154.07 476.20,153.81 479.24,152.12 482.16,154.02 484.95,159.52"/>
    </edge>
    <edge id=":38_0" function="internal">
        <lane id=":38_0_0" index="0" speed="11.17" length="15.07" shape="215.34,125.27 212.43,123.78 209.04,123.14 205.18,123.38 200.84,124.49"/>
    </edge>
    <edge id=":38_1" function="internal">
        <lane id=":38_1_0" index="0" speed="13.89" length="17.85" shape="215.34,125.27 200.68,115.10"/>
    </edge>
    <edge id=":38_2" function="internal">
        <lane id=":38_2_0" index="0" speed="7.88" length="4.00" shape="215.34,125.27 212.47,122.49"/>
    </edge>
    <edge id=":38_12" function="internal">
        <lane id=":38_12_0" index="0" speed="7.88" length="10.46" shape="212.47,122.49 211.25,119.50 211.68,116.31 213.77,112.90"/>
    </edge>
    <edge id=":38_3" function="internal">
        <lane id=":38_3_0" index="0" speed="6.36" length="9.04" shape="216.24,114.94 214.93,117.07 214.66,119.07 215.42,120.94 217.22,122.68"/>
    </edge>
    <edge id=":38_4" function="internal">
        <lane id=":38_4_0" index="0" speed="13.89" length="18.27" shape="216.24,114.94 213.15,117.83 209.12,120.56 204.80,122.86 200.84,124.49"/>
    </edge>
    <edge id=":38_5" function="internal">
        <lane id=":38_5_0" index="0" speed="8.92" length="16.52" shape="216.24,114.94 213.21,116.81 209.01,117.39 204.53,116.78 200.68,115.10"/>
    </edge>
    <edge id=":38_6" function="internal">
        <lane id=":38_6_0" index="0" speed="7.83" length="12.51" shape="202.47,112.45 205.98,114.37 209.04,115.08 211.64,114.59 213.77,112.90"/>
    </edge>
    <edge id=":38_7" function="internal">
        <lane id=":38_7_0" index="0" speed="13.89" length="17.95" shape="202.47,112.45 217.22,122.68"/>
    </edge>
    <edge id=":38_8" function="internal">
        <lane id=":38_8_0" index="0" speed="7.38" length="5.52" shape="202.47,112.45 206.63,116.07"/>
    </edge>
    <edge id=":38_13" function="internal">
        <lane id=":38_13_0" index="0" speed="7.38" length="12.33" shape="206.63,116.07 207.75,119.29 205.82,122.09 200.84,124.49"/>
    </edge>
    <edge id=":38_9" function="internal">
        <lane id=":38_9_0" index="0" speed="5.55" length="9.42" shape="199.82,121.45 202.45,120.19 203.47,118.71 202.88,117.01 200.68,115.10"/>
    </edge>
    <edge id=":38_10" function="internal">
        <lane id=":38_10_0" index="0" speed="13.89" length="16.53" shape="199.82,121.45 203.55,119.99 207.38,118.02 210.91,115.63 213.77,112.90"/>
    </edge>
    <edge id=":38_11" function="internal">
        <lane id=":38_11_0" index="0" speed="12.13" length="17.85" shape="199.82,121.45 204.33,120.55 209.27,120.49 213.84,121.22 217.22,122.68"/>
    </edge>
    <edge id=":4_0" function="internal">
        <lane id=":4_0_0" index="0" speed="13.89" length="16.70" shape="165.66,389.09 163.70,385.59 162.01,381.59 160.75,377.45 160.09,373.49"/>
    </edge>
    <edge id=":4_1" function="internal">
        <lane id=":4_1_0" index="0" speed="7.52" length="5.15" shape="165.66,389.09 163.73,384.97 163.75,384.37"/>
    </edge>
    <edge id=":4_6" function="internal">
        <lane id=":4_6_0" index="0" speed="7.52" length="10.58" shape="163.75,384.37 163.85,381.66 166.04,379.19 170.29,377.53"/>
    </edge>
    <edge id=":4_2" function="internal">
        <lane id=":4_2_0" index="0" speed="5.89" length="9.11" shape="171.02,380.65 168.56,381.60 167.29,383.04 167.22,384.95 168.34,387.34"/>
    </edge>
    <edge id=":4_3" function="internal">
        <lane id=":4_3_0" index="0" speed="7.92" length="15.45" shape="171.02,380.65 166.53,381.09 163.22,380.05 161.07,377.52 160.09,373.49"/>
    </edge>
    <edge id=":4_4" function="internal">
        <lane id=":4_4_0" index="0" speed="6.41" length="9.72" shape="163.28,373.23 163.90,375.69 165.27,377.22 167.40,377.84 170.29,377.53"/>
    </edge>
    <edge id=":4_5" function="internal">
        <lane id=":4_5_0" index="0" speed="13.89" length="15.14" shape="163.28,373.23 163.86,376.95 164.94,380.59 166.46,384.07 168.34,387.34"/>
    </edge>
    <edge id=":50_0" function="internal">
        <lane id=":50_0_0" index="0" speed="6.79" length="9.02" shape="494.40,387.06 493.59,384.76 492.24,383.19 490.34,382.33 487.91,382.20"/>
    </edge>
    <edge id=":50_1" function="internal">
        <lane id=":50_1_0" index="0" speed="13.89" length="18.81" shape="494.40,387.06 494.02,382.76 494.23,377.71 494.85,372.66 495.66,368.38"/>
    </edge>
    <edge id=":50_2" function="internal">
        <lane id=":50_2_0" index="0" speed="10.41" length="4.41" shape="494.40,387.06 494.38,383.23 494.61,382.70"/>
    </edge>
    <edge id=":50_12" function="internal">
        <lane id=":50_12_0" index="0" speed="10.41" length="13.85" shape="494.61,382.70 495.92,379.55 499.02,376.03 503.68,372.66"/>
    </edge>
    <edge id=":50_3" function="internal">
        <lane id=":50_3_0" index="0" speed="9.28" length="14.33" shape="505.34,375.40 501.50,378.12 498.92,380.86 497.59,383.63 497.53,386.42"/>
    </edge>
    <edge id=":50_4" function="internal">
        <lane id=":50_4_0" index="0" speed="13.89" length="18.81" shape="505.34,375.40 501.51,377.49 496.89,379.61 492.14,381.32 487.91,382.20"/>
    </edge>
    <edge id=":50_5" function="internal">
        <lane id=":50_5_0" index="0" speed="7.41" length="19.14" shape="505.34,375.40 499.80,377.95 496.34,377.63 494.96,374.44 495.66,368.38"/>
    </edge>
    <edge id=":50_6" function="internal">
        <lane id=":50_6_0" index="0" speed="5.48" length="9.70" shape="498.78,369.10 498.42,372.17 499.12,373.79 500.88,373.95 503.68,372.66"/>
    </edge>
    <edge id=":50_7" function="internal">
        <lane id=":50_7_0" index="0" speed="13.89" length="17.46" shape="498.78,369.10 497.97,373.18 497.36,377.75 497.15,382.33 497.53,386.42"/>
    </edge>
    <edge id=":50_8" function="internal">
        <lane id=":50_8_0" index="0" speed="10.24" length="5.24" shape="498.78,369.10 497.17,374.09"/>
    </edge>
    <edge id=":50_13" function="internal">
        <lane id=":50_13_0" index="0" speed="10.24" length="12.96" shape="497.17,374.09 497.02,374.58 494.62,378.59 491.59,381.13 487.91,382.20"/>
    </edge>
    <edge id=":50_9" function="internal">
        <lane id=":50_9_0" index="0" speed="9.09" length="14.18" shape="487.64,379.01 490.27,378.17 492.48,376.11 494.28,372.85 495.66,368.38"/>
    </edge>
    <edge id=":50_10" function="internal">
        <lane id=":50_10_0" index="0" speed="13.89" length="17.36" shape="487.64,379.01 491.65,378.20 495.93,376.65 500.07,374.68 503.68,372.66"/>
    </edge>
    <edge id=":50_11" function="internal">
        <lane id=":50_11_0" index="0" speed="8.24" length="13.76" shape="487.64,379.01 491.35,379.21 494.24,380.51 496.30,382.92 497.53,386.42"/>
    </edge>
    <edge id=":6_0" function="internal">
        <lane id=":6_0_0" index="0" speed="13.89" length="17.38" shape="420.41,281.83 418.30,285.36 415.35,288.85 411.94,291.91 408.49,294.14"/>
    </edge>
    <edge id=":6_1" function="internal">
        <lane id=":6_1_0" index="0" speed="7.54" length="5.65" shape="420.41,281.83 417.97,285.64 417.00,286.20"/>
    </edge>
    <edge id=":6_6" function="internal">
        <lane id=":6_6_0" index="0" speed="7.54" length="10.04" shape="417.00,286.20 415.11,287.29 411.83,286.79 408.14,284.14"/>
    </edge>
    <edge id=":6_2" function="internal">
        <lane id=":6_2_0" index="0" speed="5.92" length="9.14" shape="410.35,281.83 412.50,283.37 414.41,283.67 416.08,282.71 417.50,280.50"/>
    </edge>
    <edge id=":6_3" function="internal">
        <lane id=":6_3_0" index="0" speed="7.53" length="15.71" shape="410.35,281.83 413.17,285.40 413.79,288.64 412.23,291.56 408.49,294.14"/>
    </edge>
    <edge id=":6_4" function="internal">
        <lane id=":6_4_0" index="0" speed="5.89" length="9.11" shape="407.06,291.28 409.23,289.78 410.13,288.09 409.77,286.21 408.14,284.14"/>
    </edge>
    <edge id=":6_5" function="internal">
        <lane id=":6_5_0" index="0" speed="13.89" length="15.27" shape="407.06,291.28 410.28,289.29 413.18,286.75 415.62,283.78 417.50,280.50"/>
    </edge>
    <edge id=":62_0" function="internal">
        <lane id=":62_0_0" index="0" speed="7.29" length="11.13" shape="365.40,469.88 362.58,470.14 360.44,471.36 358.98,473.53 358.20,476.65"/>
    </edge>
    <edge id=":62_1" function="internal">
        <lane id=":62_1_0" index="0" speed="13.89" length="15.92" shape="365.40,469.88 361.51,469.82 357.45,470.13 353.43,470.74 349.63,471.62"/>
    </edge>
    <edge id=":62_2" function="internal">
        <lane id=":62_2_0" index="0" speed="7.71" length="14.95" shape="365.40,469.88 361.28,469.00 358.69,467.01 357.63,463.93 358.09,459.75"/>
    </edge>
    <edge id=":62_3" function="internal">
        <lane id=":62_3_0" index="0" speed="6.14" length="9.06" shape="361.19,460.55 360.91,463.08 361.55,464.95 363.12,466.15 365.61,466.69"/>
    </edge>
    <edge id=":62_4" function="internal">
        <lane id=":62_4_0" index="0" speed="13.89" length="16.39" shape="361.19,460.55 360.28,464.41 359.45,468.55 358.74,472.72 358.20,476.65"/>
    </edge>
    <edge id=":62_5" function="internal">
        <lane id=":62_5_0" index="0" speed="10.94" length="4.30" shape="361.19,460.55 359.57,463.89 359.19,464.34"/>
    </edge>
    <edge id=":62_12" function="internal">
        <lane id=":62_12_0" index="0" speed="10.94" length="12.20" shape="359.19,464.34 356.75,467.20 353.26,469.95 349.63,471.62"/>
    </edge>
    <edge id=":62_6" function="internal">
        <lane id=":62_6_0" index="0" speed="9.92" length="13.44" shape="348.78,468.54 352.20,467.21 354.89,465.30 356.86,462.81 358.09,459.75"/>
    </edge>
    <edge id=":62_7" function="internal">
        <lane id=":62_7_0" index="0" speed="13.89" length="16.99" shape="348.78,468.54 352.75,467.64 357.14,466.99 361.56,466.65 365.61,466.69"/>
    </edge>
    <edge id=":62_8" function="internal">
        <lane id=":62_8_0" index="0" speed="7.49" length="15.96" shape="348.78,468.54 353.41,467.93 356.52,469.08 358.11,471.99 358.20,476.65"/>
    </edge>
    <edge id=":62_9" function="internal">
        <lane id=":62_9_0" index="0" speed="5.83" length="9.13" shape="355.02,476.27 354.97,473.60 354.06,471.94 352.28,471.28 349.63,471.62"/>
    </edge>
    <edge id=":62_10" function="internal">
        <lane id=":62_10_0" index="0" speed="13.89" length="16.81" shape="355.02,476.27 355.58,472.27 356.31,467.96 357.17,463.67 358.09,459.75"/>
    </edge>
    <edge id=":62_11" function="internal">
        <lane id=":62_11_0" index="0" speed="8.65" length="4.93" shape="355.02,476.27 356.15,471.84 356.35,471.55"/>
    </edge>
    <edge id=":62_13" function="internal">
        <lane id=":62_13_0" index="0" speed="8.65" length="11.17" shape="356.35,471.55 358.29,468.76 361.45,467.05 365.61,466.69"/>
    </edge>
    <edge id=":64_0" function="internal">
        <lane id=":64_0_0" index="0" speed="5.70" length="9.21" shape="94.31,168.63 92.78,166.34 91.13,165.49 89.36,166.05 87.47,168.04"/>
    </edge>
    <edge id=":64_1" function="internal">
        <lane id=":64_1_0" index="0" speed="8.11" length="16.05" shape="94.31,168.63 92.72,164.05 92.87,160.36 94.76,157.53 98.38,155.58"/>
    </edge>
    <edge id=":64_2" function="internal">
        <lane id=":64_2_0" index="0" speed="6.64" length="10.39" shape="99.40,158.62 97.19,159.85 96.08,161.70 96.08,164.15 97.18,167.22"/>
    </edge>
    <edge id=":64_3" function="internal">
        <lane id=":64_3_0" index="0" speed="13.89" length="15.42" shape="99.40,158.62 95.95,160.19 92.76,162.41 89.90,165.08 87.47,168.04"/>
    </edge>
    <edge id=":64_4" function="internal">
        <lane id=":64_4_0" index="0" speed="13.89" length="17.36" shape="84.88,166.17 87.56,163.03 90.95,159.96 94.68,157.34 98.38,155.58"/>
    </edge>
    <edge id=":64_5" function="internal">
        <lane id=":64_5_0" index="0" speed="7.42" length="5.69" shape="84.88,166.17 88.28,162.59 88.99,162.36"/>
    </edge>
    <edge id=":64_6" function="internal">
        <lane id=":64_6_0" index="0" speed="7.42" length="10.88" shape="88.99,162.36 91.47,161.57 94.43,163.11 97.18,167.22"/>
    </edge>
    <edge id=":84_0" function="internal">
        <lane id=":84_0_0" index="0" speed="11.94" length="19.03" shape="1.92,295.23 0.69,290.73 0.73,286.24 2.06,281.74 4.66,277.26"/>
    </edge>
    <edge id=":84_1" function="internal">
        <lane id=":84_1_0" index="0" speed="7.68" length="6.29" shape="1.92,295.23 0.81,290.68 1.29,289.15"/>
    </edge>
    <edge id=":84_6" function="internal">
        <lane id=":84_6_0" index="0" speed="7.68" length="10.71" shape="1.29,289.15 1.82,287.45 4.95,285.54 10.19,284.95"/>
    </edge>
    <edge id=":84_2" function="internal">
        <lane id=":84_2_0" index="0" speed="6.07" length="10.11" shape="10.15,288.15 6.92,288.49 4.96,289.57 4.28,291.41 4.87,294.00"/>
    </edge>
    <edge id=":84_3" function="internal">
        <lane id=":84_3_0" index="0" speed="7.38" length="17.51" shape="10.15,288.15 4.84,287.42 2.15,285.36 2.09,281.97 4.66,277.26"/>
    </edge>
    <edge id=":84_4" function="internal">
        <lane id=":84_4_0" index="0" speed="5.58" length="9.36" shape="7.25,279.13 5.88,281.65 5.91,283.46 7.35,284.56 10.19,284.95"/>
    </edge>
    <edge id=":84_5" function="internal">
        <lane id=":84_5_0" index="0" speed="10.90" length="15.76" shape="7.25,279.13 5.07,282.88 3.94,286.61 3.88,290.32 4.87,294.00"/>
    </edge>

    <edge id="-103" from="102" to="21" priority="-1">
        <lane id="-103_0" index="0" speed="13.89" length="137.33" shape="54.55,398.30 145.80,295.67"/>
    </edge>
    <edge id="-104" from="62" to="27" priority="-1">
        <lane id="-104_0" index="0" speed="13.89" length="106.83" shape="349.63,471.62 246.64,500.00"/>
    </edge>
    <edge id="-110" from="109" to="27" priority="-1">
        <lane id="-110_0" index="0" speed="13.89" length="112.87" shape="123.81,534.04 231.75,501.03"/>
    </edge>
    <edge id="-118" from="117" to="30" priority="-1">
        <lane id="-118_0" index="0" speed="13.89" length="144.68" shape="521.64,5.47 482.26,144.69"/>
    </edge>
    <edge id="-126" from="125" to="30" priority="-1">
        <lane id="-126_0" index="0" speed="13.89" length="108.56" shape="519.99,262.32 481.95,160.64"/>
    </edge>
    <edge id="-127" from="64" to="38" priority="-1">
        <lane id="-127_0" index="0" speed="13.89" length="107.03" shape="98.38,155.58 199.82,121.45"/>
    </edge>
    <edge id="-131" from="130" to="38" priority="-1">
        <lane id="-131_0" index="0" speed="13.89" length="104.56" shape="115.78,53.98 202.47,112.45"/>
    </edge>
    <edge id="-135" from="134" to="38" priority="-1">
        <lane id="-135_0" index="0" speed="13.89" length="125.28" shape="296.29,18.58 216.24,114.94"/>
    </edge>
    <edge id="-137" from="125" to="50" priority="-1">
        <lane id="-137_0" index="0" speed="13.89" length="107.93" shape="523.17,263.96 498.78,369.10"/>
    </edge>
    <edge id="-139" from="138" to="50" priority="-1">
        <lane id="-139_0" index="0" speed="13.89" length="89.41" shape="512.25,474.66 494.40,387.06"/>
    </edge>
    <edge id="-141" from="140" to="50" priority="-1">
        <lane id="-141_0" index="0" speed="13.89" length="136.00" shape="621.67,304.94 505.34,375.40"/>
    </edge>
    <edge id="-142" from="138" to="62" priority="-1">
        <lane id="-142_0" index="0" speed="13.89" length="145.30" shape="510.36,479.77 365.40,469.88"/>
    </edge>
    <edge id="-154" from="153" to="62" priority="-1">
        <lane id="-154_0" index="0" speed="13.89" length="113.11" shape="341.34,588.55 355.02,476.27"/>
    </edge>
    <edge id="-19" from="18" to="1" priority="-1">
        <lane id="-19_0" index="0" speed="13.89" length="130.81" shape="324.74,212.82 295.89,340.41"/>
    </edge>
    <edge id="-22" from="21" to="4" priority="-1">
        <lane id="-22_0" index="0" speed="13.89" length="74.02" shape="157.16,299.46 163.28,373.23"/>
    </edge>
    <edge id="-257" from="102" to="84" priority="-1">
        <lane id="-257_0" index="0" speed="13.89" length="111.68" shape="44.73,398.38 1.92,295.23"/>
    </edge>
    <edge id="-258" from="64" to="84" priority="-1">
        <lane id="-258_0" index="0" speed="13.89" length="137.02" shape="87.47,168.04 7.25,279.13"/>
    </edge>
    <edge id="-259" from="109" to="102" priority="-1">
        <lane id="-259_0" index="0" speed="13.89" length="134.93" shape="112.39,532.61 51.08,412.41"/>
    </edge>
    <edge id="-261" from="260" to="109" priority="-1">
        <lane id="-261_0" index="0" speed="13.89" length="96.16" shape="161.56,631.68 118.87,545.51"/>
    </edge>
    <edge id="-269" from="268" to="117" priority="-1">
        <lane id="-269_0" index="0" speed="13.89" length="99.71" shape="417.37,-1.60 517.07,-0.64"/>
    </edge>
    <edge id="-28" from="27" to="4" priority="-1">
        <lane id="-28_0" index="0" speed="13.89" length="125.43" shape="234.25,494.10 165.66,389.09"/>
    </edge>
    <edge id="-29" from="18" to="6" priority="-1">
        <lane id="-29_0" index="0" speed="13.89" length="106.41" shape="333.45,208.28 410.35,281.83"/>
    </edge>
    <edge id="-3" from="2" to="1" priority="-1">
        <lane id="-3_0" index="0" speed="13.89" length="77.71" shape="371.67,388.78 301.01,356.44"/>
    </edge>
    <edge id="-31" from="30" to="6" priority="-1">
        <lane id="-31_0" index="0" speed="13.89" length="133.50" shape="475.94,160.42 420.41,281.83"/>
    </edge>
    <edge id="-39" from="38" to="18" priority="-1">
        <lane id="-39_0" index="0" speed="13.89" length="124.61" shape="217.22,122.68 318.24,195.64"/>
    </edge>
    <edge id="-45" from="44" to="18" priority="-1">
        <lane id="-45_0" index="0" speed="13.89" length="137.88" shape="186.52,253.54 315.50,204.78"/>
    </edge>
    <edge id="-5" from="4" to="1" priority="-1">
        <lane id="-5_0" index="0" speed="13.89" length="118.62" shape="170.29,377.53 285.75,350.36"/>
    </edge>
    <edge id="-51" from="50" to="2" priority="-1">
        <lane id="-51_0" index="0" speed="13.89" length="104.73" shape="487.91,382.20 383.55,390.96"/>
    </edge>
    <edge id="-63" from="62" to="2" priority="-1">
        <lane id="-63_0" index="0" speed="13.89" length="66.59" shape="358.09,459.75 374.76,395.28"/>
    </edge>
    <edge id="-65" from="64" to="21" priority="-1">
        <lane id="-65_0" index="0" speed="13.89" length="124.68" shape="97.18,167.22 152.01,279.20"/>
    </edge>
    <edge id="-7" from="6" to="1" priority="-1">
        <lane id="-7_0" index="0" speed="13.89" length="118.70" shape="408.49,294.14 302.29,347.17"/>
    </edge>
    <edge id="-85" from="84" to="21" priority="-1">
        <lane id="-85_0" index="0" speed="13.89" length="133.43" shape="10.19,284.95 143.62,286.44"/>
    </edge>
    <edge id="103" from="21" to="102" priority="-1">
        <lane id="103_0" index="0" speed="13.89" length="137.33" shape="148.19,297.80 56.94,400.43"/>
    </edge>
    <edge id="104" from="27" to="62" priority="-1">
        <lane id="104_0" index="0" speed="13.89" length="106.83" shape="245.79,496.91 348.78,468.54"/>
    </edge>
    <edge id="110" from="27" to="109" priority="-1">
        <lane id="110_0" index="0" speed="13.89" length="112.87" shape="232.68,504.09 124.75,537.10"/>
    </edge>
    <edge id="118" from="30" to="117" priority="-1">
        <lane id="118_0" index="0" speed="13.89" length="144.68" shape="479.18,143.82 518.56,4.59"/>
    </edge>
    <edge id="126" from="30" to="125" priority="-1">
        <lane id="126_0" index="0" speed="13.89" length="108.56" shape="484.95,159.52 522.99,261.20"/>
    </edge>
    <edge id="127" from="38" to="64" priority="-1">
        <lane id="127_0" index="0" speed="13.89" length="107.03" shape="200.84,124.49 99.40,158.62"/>
    </edge>
    <edge id="131" from="38" to="130" priority="-1">
        <lane id="131_0" index="0" speed="13.89" length="104.56" shape="200.68,115.10 114.00,56.64"/>
    </edge>
    <edge id="135" from="38" to="134" priority="-1">
        <lane id="135_0" index="0" speed="13.89" length="125.28" shape="213.77,112.90 293.83,16.54"/>
    </edge>
    <edge id="137" from="50" to="125" priority="-1">
        <lane id="137_0" index="0" speed="13.89" length="107.93" shape="495.66,368.38 520.05,263.24"/>
    </edge>
    <edge id="139" from="50" to="138" priority="-1">
        <lane id="139_0" index="0" speed="13.89" length="89.41" shape="497.53,386.42 515.39,474.02"/>
    </edge>
    <edge id="141" from="50" to="140" priority="-1">
        <lane id="141_0" index="0" speed="13.89" length="136.00" shape="503.68,372.66 620.01,302.20"/>
    </edge>
    <edge id="142" from="62" to="138" priority="-1">
        <lane id="142_0" index="0" speed="13.89" length="145.30" shape="365.61,466.69 510.58,476.58"/>
    </edge>
    <edge id="154" from="62" to="153" priority="-1">
        <lane id="154_0" index="0" speed="13.89" length="113.11" shape="358.20,476.65 344.52,588.93"/>
    </edge>
    <edge id="19" from="1" to="18" priority="-1">
        <lane id="19_0" index="0" speed="13.89" length="130.81" shape="292.77,339.70 321.62,212.11"/>
    </edge>
    <edge id="22" from="4" to="21" priority="-1">
        <lane id="22_0" index="0" speed="13.89" length="74.02" shape="160.09,373.49 153.97,299.72"/>
    </edge>
    <edge id="257" from="84" to="102" priority="-1">
        <lane id="257_0" index="0" speed="13.89" length="111.68" shape="4.87,294.00 47.69,397.15"/>
    </edge>
    <edge id="258" from="84" to="64" priority="-1">
        <lane id="258_0" index="0" speed="13.89" length="137.02" shape="4.66,277.26 84.88,166.17"/>
    </edge>
    <edge id="259" from="102" to="109" priority="-1">
        <lane id="259_0" index="0" speed="13.89" length="134.93" shape="53.94,410.95 115.24,531.16"/>
    </edge>
    <edge id="261" from="109" to="260" priority="-1">
        <lane id="261_0" index="0" speed="13.89" length="96.16" shape="121.73,544.09 164.42,630.26"/>
    </edge>
    <edge id="269" from="117" to="268" priority="-1">
        <lane id="269_0" index="0" speed="13.89" length="99.71" shape="517.04,2.56 417.33,1.60"/>
    </edge>
    <edge id="28" from="4" to="27" priority="-1">
        <lane id="28_0" index="0" speed="13.89" length="125.43" shape="168.34,387.34 236.93,492.35"/>
    </edge>
    <edge id="29" from="6" to="18" priority="-1">
        <lane id="29_0" index="0" speed="13.89" length="106.41" shape="408.14,284.14 331.24,210.59"/>
    </edge>
    <edge id="3" from="1" to="2" priority="-1">
        <lane id="3_0" index="0" speed="13.89" length="77.71" shape="302.35,353.53 373.00,385.87"/>
    </edge>
    <edge id="31" from="6" to="30" priority="-1">
        <lane id="31_0" index="0" speed="13.89" length="133.50" shape="417.50,280.50 473.03,159.09"/>
    </edge>
    <edge id="39" from="18" to="38" priority="-1">
        <lane id="39_0" index="0" speed="13.89" length="124.61" shape="316.37,198.23 215.34,125.27"/>
    </edge>
    <edge id="45" from="18" to="44" priority="-1">
        <lane id="45_0" index="0" speed="13.89" length="137.88" shape="316.63,207.78 187.66,256.54"/>
    </edge>
    <edge id="5" from="1" to="4" priority="-1">
        <lane id="5_0" index="0" speed="13.89" length="118.62" shape="286.49,353.47 171.02,380.65"/>
    </edge>
    <edge id="51" from="2" to="50" priority="-1">
        <lane id="51_0" index="0" speed="13.89" length="104.73" shape="383.29,387.78 487.64,379.01"/>
    </edge>
    <edge id="63" from="2" to="62" priority="-1">
        <lane id="63_0" index="0" speed="13.89" length="66.59" shape="377.86,396.08 361.19,460.55"/>
    </edge>
    <edge id="65" from="21" to="64" priority="-1">
        <lane id="65_0" index="0" speed="13.89" length="124.68" shape="149.14,280.61 94.31,168.63"/>
    </edge>
    <edge id="7" from="1" to="6" priority="-1">
        <lane id="7_0" index="0" speed="13.89" length="118.70" shape="300.86,344.31 407.06,291.28"/>
    </edge>
    <edge id="85" from="21" to="84" priority="-1">
        <lane id="85_0" index="0" speed="13.89" length="133.43" shape="143.58,289.64 10.15,288.15"/>
    </edge>

    <junction id="1" type="priority" x="291.96" y="350.54" incLanes="-3_0 -7_0 -19_0 -5_0" intLanes=":1_0_0 :1_1_0 :1_2_0 :1_3_0 :1_4_0 :1_12_0 :1_6_0 :1_7_0 :1_8_0 :1_9_0 :1_10_0 :1_13_0" shape="300.35,357.90 303.01,352.08 301.39,350.95 301.19,350.38 301.39,349.79 302.00,349.20 303.01,348.60 300.15,342.87 298.26,343.43 297.68,343.24 297.36,342.73 297.28,341.90 297.45,340.76 291.21,339.35 290.51,341.98 289.70,344.19 288.79,345.98 287.76,347.34 286.63,348.28 285.39,348.80 286.85,355.03 289.75,354.49 291.94,354.43 293.77,354.79 295.55,355.53 297.64,356.58">
        <request index="0"  response="000000010000" foes="000100010000" cont="0"/>
        <request index="1"  response="111000110000" foes="111100110000" cont="0"/>
        <request index="2"  response="110011110000" foes="110111110000" cont="0"/>
        <request index="3"  response="000000000000" foes="100010000000" cont="0"/>
        <request index="4"  response="000000000000" foes="100110000111" cont="0"/>
        <request index="5"  response="011000000000" foes="111110000110" cont="1"/>
        <request index="6"  response="010000000000" foes="010000000100" cont="0"/>
        <request index="7"  response="110000111000" foes="110000111100" cont="0"/>
        <request index="8"  response="110000110111" foes="110000110111" cont="0"/>
        <request index="9"  response="000000000000" foes="000000100010" cont="0"/>
        <request index="10" response="000000000000" foes="000111100110" cont="0"/>
        <request index="11" response="000000111000" foes="000110111110" cont="1"/>
    </junction>
    <junction id="102" type="priority" x="49.70" y="406.17" incLanes="-259_0 103_0 257_0" intLanes=":102_0_0 :102_6_0 :102_2_0 :102_3_0 :102_4_0 :102_5_0" shape="49.66,413.13 55.36,410.23 54.86,407.67 55.15,406.26 55.79,404.76 56.79,403.17 58.14,401.49 53.36,397.24 51.71,398.49 50.98,398.56 50.31,398.26 49.71,397.58 49.17,396.54 43.25,398.99">
        <request index="0" response="000000" foes="001000" cont="0"/>
        <request index="1" response="110000" foes="111000" cont="1"/>
        <request index="2" response="100000" foes="100000" cont="0"/>
        <request index="3" response="100011" foes="100011" cont="0"/>
        <request index="4" response="000000" foes="000010" cont="0"/>
        <request index="5" response="000000" foes="001110" cont="0"/>
    </junction>
    <junction id="109" type="priority" x="116.85" y="537.84" incLanes="-261_0 110_0 259_0" intLanes=":109_0_0 :109_6_0 :109_2_0 :109_3_0 :109_4_0 :109_5_0" shape="117.43,546.22 123.17,543.38 122.61,541.26 122.79,540.40 123.29,539.68 124.10,539.08 125.22,538.63 123.34,532.51 120.44,532.94 119.24,532.73 118.21,532.25 117.35,531.48 116.66,530.43 110.96,533.34">
        <request index="0" response="000000" foes="001000" cont="0"/>
        <request index="1" response="110000" foes="111000" cont="1"/>
        <request index="2" response="100000" foes="100000" cont="0"/>
        <request index="3" response="100011" foes="100011" cont="0"/>
        <request index="4" response="000000" foes="000010" cont="0"/>
        <request index="5" response="000000" foes="001110" cont="0"/>
    </junction>
    <junction id="117" type="priority" x="521.24" y="1.00" incLanes="-269_0 118_0" intLanes=":117_0_0 :117_1_0" shape="517.08,-2.24 517.02,4.16 523.18,5.90 523.64,3.44 523.52,1.41 522.80,-0.16 521.48,-1.30 519.58,-1.99">
        <request index="0" response="00" foes="00" cont="0"/>
        <request index="1" response="00" foes="00" cont="0"/>
    </junction>
    <junction id="125" type="priority" x="521.83" y="262.66" incLanes="126_0 137_0" intLanes=":125_0_0 :125_1_0" shape="524.49,260.63 518.49,262.88 524.73,264.32 525.00,262.95 525.01,262.45 524.93,261.96 524.76,261.38">
        <request index="0" response="00" foes="00" cont="0"/>
        <request index="1" response="00" foes="00" cont="0"/>
    </junction>
    <junction id="130" type="dead_end" x="114.89" y="55.31" incLanes="131_0" intLanes="" shape="114.89,55.31 113.10,57.96 114.89,55.31"/>
    <junction id="134" type="dead_end" x="295.06" y="17.56" incLanes="135_0" intLanes="" shape="295.06,17.56 292.60,15.52 295.06,17.56"/>
    <junction id="138" type="priority" x="514.66" y="478.46" incLanes="139_0 142_0" intLanes=":138_0_0 :138_1_0" shape="516.96,473.70 510.69,474.98 510.25,481.37 512.77,481.31 514.72,480.77 516.12,479.74 516.96,478.21 517.24,476.20">
        <request index="0" response="00" foes="00" cont="0"/>
        <request index="1" response="00" foes="00" cont="0"/>
    </junction>
    <junction id="140" type="dead_end" x="620.84" y="303.57" incLanes="141_0" intLanes="" shape="620.84,303.57 619.18,300.83 620.84,303.57"/>
    <junction id="153" type="dead_end" x="342.93" y="588.74" incLanes="154_0" intLanes="" shape="342.93,588.74 346.11,589.13 342.93,588.74"/>
    <junction id="18" type="priority" x="325.37" y="202.76" incLanes="29_0 -39_0 -45_0 19_0" intLanes=":18_0_0 :18_1_0 :18_2_0 :18_3_0 :18_12_0 :18_13_0 :18_6_0 :18_7_0 :18_8_0 :18_9_0 :18_10_0 :18_11_0" shape="330.14,211.75 334.56,207.12 331.47,204.18 329.16,202.04 327.20,200.33 325.16,198.72 322.63,196.84 319.18,194.34 315.43,199.53 316.82,200.99 316.93,201.64 316.65,202.24 315.98,202.79 314.93,203.29 317.19,209.27 319.18,208.92 319.78,209.19 320.13,209.75 320.22,210.61 320.05,211.76 326.30,213.17 327.14,211.15 327.73,210.72 328.42,210.68 329.23,211.02">
        <request index="0"  response="000000000000" foes="000100010000" cont="0"/>
        <request index="1"  response="000000000000" foes="111100110000" cont="0"/>
        <request index="2"  response="000000000000" foes="110011110000" cont="0"/>
        <request index="3"  response="000000000000" foes="100010000000" cont="0"/>
        <request index="4"  response="000000000111" foes="100110000111" cont="1"/>
        <request index="5"  response="000000000110" foes="011110000110" cont="1"/>
        <request index="6"  response="000000000100" foes="010000000100" cont="0"/>
        <request index="7"  response="000000111100" foes="110000111100" cont="0"/>
        <request index="8"  response="000000110011" foes="110000110011" cont="0"/>
        <request index="9"  response="000000100010" foes="000000100010" cont="0"/>
        <request index="10" response="000111100110" foes="000111100110" cont="0"/>
        <request index="11" response="000110011110" foes="000110011110" cont="0"/>
    </junction>
    <junction id="2" type="priority" x="377.82" y="389.84" incLanes="-51_0 3_0 -63_0" intLanes=":2_0_0 :2_1_0 :2_2_0 :2_6_0 :2_4_0 :2_5_0" shape="383.69,392.56 383.15,386.18 381.09,386.33 379.53,386.35 378.25,386.20 377.01,385.86 375.56,385.28 373.67,384.42 371.00,390.24 372.60,391.37 373.08,392.10 373.34,392.92 373.38,393.85 373.21,394.88 379.41,396.48 380.30,394.43 380.95,393.68 381.73,393.12 382.64,392.75">
        <request index="0" response="000000" foes="001000" cont="0"/>
        <request index="1" response="000000" foes="111000" cont="0"/>
        <request index="2" response="000000" foes="100000" cont="0"/>
        <request index="3" response="000011" foes="100011" cont="1"/>
        <request index="4" response="000010" foes="000010" cont="0"/>
        <request index="5" response="001110" foes="001110" cont="0"/>
    </junction>
    <junction id="21" type="priority" x="154.62" y="288.16" incLanes="22_0 -65_0 -85_0 -103_0" intLanes=":21_0_0 :21_1_0 :21_2_0 :21_3_0 :21_12_0 :21_13_0 :21_6_0 :21_7_0 :21_8_0 :21_9_0 :21_10_0 :21_11_0" shape="152.38,299.86 158.76,299.33 158.38,294.73 158.04,291.31 157.54,288.51 156.73,285.81 155.42,282.65 153.45,278.50 147.70,281.31 148.03,283.30 147.57,283.99 146.68,284.47 145.37,284.76 143.63,284.84 143.56,291.24 145.46,291.63 145.82,292.10 145.80,292.75 145.40,293.59 144.61,294.61 149.39,298.86 150.90,297.64 151.47,297.61 151.90,297.97 152.20,298.72">
        <request index="0"  response="000000000000" foes="000100010000" cont="0"/>
        <request index="1"  response="000000000000" foes="111100110000" cont="0"/>
        <request index="2"  response="000000000000" foes="110011110000" cont="0"/>
        <request index="3"  response="000000000000" foes="100010000000" cont="0"/>
        <request index="4"  response="000000000111" foes="100110000111" cont="1"/>
        <request index="5"  response="000000000110" foes="011110000110" cont="1"/>
        <request index="6"  response="000000000100" foes="010000000100" cont="0"/>
        <request index="7"  response="000000111100" foes="110000111100" cont="0"/>
        <request index="8"  response="000000110011" foes="110000110011" cont="0"/>
        <request index="9"  response="000000100010" foes="000000100010" cont="0"/>
        <request index="10" response="000111100110" foes="000111100110" cont="0"/>
        <request index="11" response="000110011110" foes="000110011110" cont="0"/>
    </junction>
    <junction id="260" type="dead_end" x="162.99" y="630.97" incLanes="261_0" intLanes="" shape="162.99,630.97 165.86,629.55 162.99,630.97"/>
    <junction id="268" type="dead_end" x="417.35" y="0.00" incLanes="269_0" intLanes="" shape="417.35,-0.00 417.32,3.20 417.35,-0.00"/>
    <junction id="27" type="priority" x="240.11" y="500.14" incLanes="-104_0 28_0 -110_0" intLanes=":27_0_0 :27_6_0 :27_2_0 :27_3_0 :27_4_0 :27_5_0" shape="247.07,501.54 245.37,495.37 242.87,495.41 241.67,494.93 240.50,494.11 239.37,492.96 238.27,491.48 232.91,494.98 233.71,496.97 233.60,497.78 233.16,498.47 232.39,499.04 231.28,499.50 233.15,505.62">
        <request index="0" response="000000" foes="001000" cont="0"/>
        <request index="1" response="110000" foes="111000" cont="1"/>
        <request index="2" response="100000" foes="100000" cont="0"/>
        <request index="3" response="100011" foes="100011" cont="0"/>
        <request index="4" response="000000" foes="000010" cont="0"/>
        <request index="5" response="000000" foes="001110" cont="0"/>
    </junction>
    <junction id="30" type="priority" x="479.35" y="149.11" incLanes="-126_0 -118_0 31_0" intLanes=":30_0_0 :30_1_0 :30_2_0 :30_3_0 :30_4_0 :30_6_0" shape="480.46,161.20 486.45,158.96 485.26,156.11 484.24,153.94 483.48,152.11 483.09,150.25 483.16,148.04 483.80,145.12 477.64,143.38 476.66,146.69 475.84,149.11 475.04,151.06 474.15,152.98 473.04,155.29 471.57,158.43 477.39,161.09 478.47,159.48 478.99,159.30 479.49,159.52 479.98,160.15">
        <request index="0" response="001000" foes="001000" cont="0"/>
        <request index="1" response="111000" foes="111000" cont="0"/>
        <request index="2" response="000000" foes="100000" cont="0"/>
        <request index="3" response="000000" foes="100011" cont="0"/>
        <request index="4" response="000000" foes="000010" cont="0"/>
        <request index="5" response="001100" foes="001110" cont="1"/>
    </junction>
    <junction id="38" type="priority" x="210.26" y="119.63" incLanes="39_0 -135_0 -131_0 -127_0" intLanes=":38_0_0 :38_1_0 :38_12_0 :38_3_0 :38_4_0 :38_5_0 :38_6_0 :38_7_0 :38_13_0 :38_9_0 :38_10_0 :38_11_0" shape="214.41,126.57 218.15,121.38 216.64,119.74 216.36,118.86 216.41,117.93 216.77,116.97 217.47,115.96 212.54,111.87 210.24,113.34 208.80,113.43 207.18,113.09 205.36,112.32 203.36,111.12 199.79,116.43 201.21,117.81 201.32,118.42 201.05,118.98 200.38,119.49 199.31,119.94 201.35,126.00 204.04,125.24 206.52,124.82 208.80,124.74 210.87,125.00 212.74,125.62">
        <request index="0"  response="000000000000" foes="000100010000" cont="0"/>
        <request index="1"  response="000000000000" foes="111100110000" cont="0"/>
        <request index="2"  response="000011000000" foes="110011110000" cont="1"/>
        <request index="3"  response="000010000000" foes="100010000000" cont="0"/>
        <request index="4"  response="000110000111" foes="100110000111" cont="0"/>
        <request index="5"  response="011110000110" foes="011110000110" cont="0"/>
        <request index="6"  response="000000000000" foes="010000000100" cont="0"/>
        <request index="7"  response="000000000000" foes="110000111100" cont="0"/>
        <request index="8"  response="000000000011" foes="110000110011" cont="1"/>
        <request index="9"  response="000000000010" foes="000000100010" cont="0"/>
        <request index="10" response="000111000110" foes="000111100110" cont="0"/>
        <request index="11" response="000110011110" foes="000110011110" cont="0"/>
    </junction>
    <junction id="4" type="priority" x="162.32" y="381.05" incLanes="-28_0 5_0 -22_0" intLanes=":4_0_0 :4_6_0 :4_2_0 :4_3_0 :4_4_0 :4_5_0" shape="164.32,389.97 169.68,386.47 168.90,384.51 169.01,383.73 169.47,383.08 170.26,382.58 171.39,382.20 169.92,375.97 167.26,376.15 166.30,375.81 165.58,375.19 165.10,374.29 164.87,373.10 158.49,373.63 158.84,377.33 159.27,380.09 159.90,382.32 160.86,384.42 162.29,386.84">
        <request index="0" response="000000" foes="001000" cont="0"/>
        <request index="1" response="110000" foes="111000" cont="1"/>
        <request index="2" response="100000" foes="100000" cont="0"/>
        <request index="3" response="100011" foes="100011" cont="0"/>
        <request index="4" response="000000" foes="000010" cont="0"/>
        <request index="5" response="000000" foes="001110" cont="0"/>
    </junction>
    <junction id="44" type="dead_end" x="187.09" y="255.04" incLanes="45_0" intLanes="" shape="187.09,255.04 188.22,258.03 187.09,255.04"/>
    <junction id="50" type="priority" x="494.60" y="380.03" incLanes="-139_0 -141_0 -137_0 51_0" intLanes=":50_0_0 :50_1_0 :50_12_0 :50_3_0 :50_4_0 :50_5_0 :50_6_0 :50_7_0 :50_13_0 :50_9_0 :50_10_0 :50_11_0" shape="492.83,387.38 499.10,386.10 499.48,383.06 500.41,381.52 501.84,379.95 503.76,378.37 506.17,376.76 502.85,371.29 501.05,372.01 500.51,371.87 500.21,371.40 500.15,370.60 500.34,369.47 494.10,368.02 493.34,370.79 492.44,373.07 491.41,374.88 490.24,376.20 488.94,377.05 487.51,377.41 488.05,383.79 490.35,384.04 491.24,384.52 491.94,385.24 492.48,386.19">
        <request index="0"  response="000000000000" foes="000100010000" cont="0"/>
        <request index="1"  response="000000000000" foes="111100110000" cont="0"/>
        <request index="2"  response="000011000000" foes="110111110000" cont="1"/>
        <request index="3"  response="000010000000" foes="100010000000" cont="0"/>
        <request index="4"  response="000110000111" foes="100110000111" cont="0"/>
        <request index="5"  response="011110000110" foes="011110000110" cont="0"/>
        <request index="6"  response="000000000000" foes="010000000100" cont="0"/>
        <request index="7"  response="000000000000" foes="110000111100" cont="0"/>
        <request index="8"  response="000000000111" foes="110000110111" cont="1"/>
        <request index="9"  response="000000000010" foes="000000100010" cont="0"/>
        <request index="10" response="000111000110" foes="000111100110" cont="0"/>
        <request index="11" response="000110011110" foes="000110011110" cont="0"/>
    </junction>
    <junction id="6" type="priority" x="415.42" y="288.89" incLanes="-31_0 -29_0 7_0" intLanes=":6_0_0 :6_6_0 :6_2_0 :6_3_0 :6_4_0 :6_5_0" shape="421.86,282.49 416.04,279.83 414.80,281.54 414.07,281.86 413.27,281.82 412.39,281.42 411.45,280.67 407.03,285.29 408.24,287.03 408.30,287.81 408.01,288.55 407.36,289.22 406.34,289.85 409.20,295.57 412.70,293.77 415.26,292.21 417.17,290.61 418.71,288.66 420.18,286.05">
        <request index="0" response="000000" foes="001000" cont="0"/>
        <request index="1" response="110000" foes="111000" cont="1"/>
        <request index="2" response="100000" foes="100000" cont="0"/>
        <request index="3" response="100011" foes="100011" cont="0"/>
        <request index="4" response="000000" foes="000010" cont="0"/>
        <request index="5" response="000000" foes="001110" cont="0"/>
    </junction>
    <junction id="62" type="priority" x="357.67" y="467.75" incLanes="-142_0 63_0 104_0 -154_0" intLanes=":62_0_0 :62_1_0 :62_2_0 :62_3_0 :62_4_0 :62_12_0 :62_6_0 :62_7_0 :62_8_0 :62_9_0 :62_10_0 :62_13_0" shape="365.29,471.48 365.72,465.09 363.62,464.51 362.98,463.92 362.62,463.13 362.54,462.14 362.73,460.95 356.54,459.34 354.96,462.78 353.74,464.16 352.24,465.33 350.44,466.27 348.36,467.00 350.06,473.17 352.15,473.02 352.83,473.36 353.27,473.99 353.47,474.89 353.43,476.07 359.79,476.85 360.71,473.72 361.51,472.66 362.54,471.93 363.80,471.54">
        <request index="0"  response="000000010000" foes="000100010000" cont="0"/>
        <request index="1"  response="111000110000" foes="111100110000" cont="0"/>
        <request index="2"  response="110011110000" foes="110011110000" cont="0"/>
        <request index="3"  response="000000000000" foes="100010000000" cont="0"/>
        <request index="4"  response="000000000000" foes="100110000111" cont="0"/>
        <request index="5"  response="011000000000" foes="111110000110" cont="1"/>
        <request index="6"  response="010000000000" foes="010000000100" cont="0"/>
        <request index="7"  response="110000111000" foes="110000111100" cont="0"/>
        <request index="8"  response="110000110011" foes="110000110011" cont="0"/>
        <request index="9"  response="000000000000" foes="000000100010" cont="0"/>
        <request index="10" response="000000000000" foes="000111100110" cont="0"/>
        <request index="11" response="000000111000" foes="000110111110" cont="1"/>
    </junction>
    <junction id="64" type="priority" x="91.64" y="159.54" incLanes="65_0 127_0 258_0" intLanes=":64_0_0 :64_1_0 :64_2_0 :64_3_0 :64_4_0 :64_6_0" shape="92.87,169.33 98.62,166.52 97.65,163.54 97.69,162.37 98.08,161.41 98.82,160.67 99.91,160.13 97.87,154.07 94.20,155.39 91.52,156.61 89.49,157.98 87.73,159.71 85.89,162.06 83.58,165.23 88.77,168.98 90.27,167.58 90.97,167.45 91.63,167.69 92.27,168.32">
        <request index="0" response="001000" foes="001000" cont="0"/>
        <request index="1" response="111000" foes="111000" cont="0"/>
        <request index="2" response="000000" foes="100000" cont="0"/>
        <request index="3" response="000000" foes="100011" cont="0"/>
        <request index="4" response="000000" foes="000010" cont="0"/>
        <request index="5" response="001100" foes="001110" cont="1"/>
    </junction>
    <junction id="84" type="priority" x="0.00" y="286.44" incLanes="-257_0 85_0 -258_0" intLanes=":84_0_0 :84_6_0 :84_2_0 :84_3_0 :84_4_0 :84_5_0" shape="0.44,295.84 6.35,293.39 6.09,291.34 6.53,290.63 7.35,290.13 8.55,289.84 10.14,289.75 10.21,283.35 8.25,282.97 7.79,282.51 7.69,281.87 7.95,281.06 8.55,280.07 3.36,276.32 1.34,279.55 -0.08,282.80 -0.87,286.05 -1.05,289.31 -0.61,292.57">
        <request index="0" response="000000" foes="001000" cont="0"/>
        <request index="1" response="110000" foes="111000" cont="1"/>
        <request index="2" response="100000" foes="100000" cont="0"/>
        <request index="3" response="100011" foes="100011" cont="0"/>
        <request index="4" response="000000" foes="000010" cont="0"/>
        <request index="5" response="000000" foes="001110" cont="0"/>
    </junction>

    <junction id=":1_12_0" type="internal" x="296.96" y="349.07" incLanes=":1_5_0 -5_0" intLanes=":1_1_0 :1_2_0 :1_7_0 :1_8_0 :1_9_0 :1_10_0"/>
    <junction id=":1_13_0" type="internal" x="289.05" y="350.13" incLanes=":1_11_0 -7_0" intLanes=":1_1_0 :1_2_0 :1_3_0 :1_4_0 :1_7_0 :1_8_0"/>
    <junction id=":102_6_0" type="internal" x="50.09" y="408.65" incLanes=":102_1_0 257_0" intLanes=":102_3_0 :102_4_0 :102_5_0"/>
    <junction id=":109_6_0" type="internal" x="117.57" y="541.55" incLanes=":109_1_0 259_0" intLanes=":109_3_0 :109_4_0 :109_5_0"/>
    <junction id=":18_12_0" type="internal" x="322.23" y="199.54" incLanes=":18_4_0 29_0" intLanes=":18_0_0 :18_1_0 :18_2_0 :18_7_0 :18_8_0 :18_11_0"/>
    <junction id=":18_13_0" type="internal" x="322.10" y="199.34" incLanes=":18_5_0 29_0" intLanes=":18_1_0 :18_2_0 :18_7_0 :18_8_0 :18_9_0 :18_10_0"/>
    <junction id=":2_6_0" type="internal" x="375.91" y="387.78" incLanes=":2_3_0 -51_0" intLanes=":2_0_0 :2_1_0 :2_5_0"/>
    <junction id=":21_12_0" type="internal" x="153.43" y="284.86" incLanes=":21_4_0 22_0" intLanes=":21_0_0 :21_1_0 :21_2_0 :21_7_0 :21_8_0 :21_11_0"/>
    <junction id=":21_13_0" type="internal" x="153.34" y="284.16" incLanes=":21_5_0 22_0" intLanes=":21_1_0 :21_2_0 :21_7_0 :21_8_0 :21_9_0 :21_10_0"/>
    <junction id=":27_6_0" type="internal" x="243.16" y="500.38" incLanes=":27_1_0 -110_0" intLanes=":27_3_0 :27_4_0 :27_5_0"/>
    <junction id=":30_6_0" type="internal" x="476.04" y="154.07" incLanes=":30_5_0 -118_0" intLanes=":30_1_0 :30_2_0 :30_3_0"/>
    <junction id=":38_12_0" type="internal" x="212.47" y="122.49" incLanes=":38_2_0 -131_0" intLanes=":38_4_0 :38_5_0 :38_6_0 :38_7_0 :38_10_0 :38_11_0"/>
    <junction id=":38_13_0" type="internal" x="206.63" y="116.07" incLanes=":38_8_0 39_0" intLanes=":38_0_0 :38_1_0 :38_4_0 :38_5_0 :38_10_0 :38_11_0"/>
    <junction id=":4_6_0" type="internal" x="163.75" y="384.37" incLanes=":4_1_0 -22_0" intLanes=":4_3_0 :4_4_0 :4_5_0"/>
    <junction id=":50_12_0" type="internal" x="494.61" y="382.70" incLanes=":50_2_0 -137_0" intLanes=":50_4_0 :50_5_0 :50_6_0 :50_7_0 :50_10_0 :50_11_0"/>
    <junction id=":50_13_0" type="internal" x="497.17" y="374.09" incLanes=":50_8_0 -139_0" intLanes=":50_0_0 :50_1_0 :50_4_0 :50_5_0 :50_10_0 :50_11_0"/>
    <junction id=":6_6_0" type="internal" x="417.00" y="286.20" incLanes=":6_1_0 7_0" intLanes=":6_3_0 :6_4_0 :6_5_0"/>
    <junction id=":62_12_0" type="internal" x="359.19" y="464.34" incLanes=":62_5_0 -154_0" intLanes=":62_1_0 :62_2_0 :62_7_0 :62_8_0 :62_9_0 :62_10_0"/>
    <junction id=":62_13_0" type="internal" x="356.35" y="471.55" incLanes=":62_11_0 63_0" intLanes=":62_1_0 :62_2_0 :62_3_0 :62_4_0 :62_7_0 :62_8_0"/>
    <junction id=":64_6_0" type="internal" x="88.99" y="162.36" incLanes=":64_5_0 127_0" intLanes=":64_1_0 :64_2_0 :64_3_0"/>
    <junction id=":84_6_0" type="internal" x="1.29" y="289.15" incLanes=":84_1_0 -258_0" intLanes=":84_3_0 :84_4_0 :84_5_0"/>

    <connection from="-103" to="85" fromLane="0" toLane="0" via=":21_9_0" dir="r" state="m"/>
    <connection from="-103" to="65" fromLane="0" toLane="0" via=":21_10_0" dir="R" state="m"/>
    <connection from="-103" to="-22" fromLane="0" toLane="0" via=":21_11_0" dir="l" state="m"/>
    <connection from="-104" to="110" fromLane="0" toLane="0" via=":27_0_0" dir="s" state="M"/>
    <connection from="-104" to="-28" fromLane="0" toLane="0" via=":27_1_0" dir="l" state="m"/>
    <connection from="-110" to="-28" fromLane="0" toLane="0" via=":27_4_0" dir="r" state="M"/>
    <connection from="-110" to="104" fromLane="0" toLane="0" via=":27_5_0" dir="s" state="M"/>
    <connection from="-118" to="126" fromLane="0" toLane="0" via=":30_2_0" dir="R" state="M"/>
    <connection from="-118" to="-31" fromLane="0" toLane="0" via=":30_3_0" dir="s" state="M"/>
    <connection from="-126" to="-31" fromLane="0" toLane="0" via=":30_0_0" dir="r" state="m"/>
    <connection from="-126" to="118" fromLane="0" toLane="0" via=":30_1_0" dir="s" state="m"/>
    <connection from="-127" to="131" fromLane="0" toLane="0" via=":38_9_0" dir="r" state="m"/>
    <connection from="-127" to="135" fromLane="0" toLane="0" via=":38_10_0" dir="s" state="m"/>
    <connection from="-127" to="-39" fromLane="0" toLane="0" via=":38_11_0" dir="l" state="m"/>
    <connection from="-131" to="135" fromLane="0" toLane="0" via=":38_6_0" dir="r" state="M"/>
    <connection from="-131" to="-39" fromLane="0" toLane="0" via=":38_7_0" dir="s" state="M"/>
    <connection from="-131" to="127" fromLane="0" toLane="0" via=":38_8_0" dir="l" state="m"/>
    <connection from="-135" to="-39" fromLane="0" toLane="0" via=":38_3_0" dir="r" state="m"/>
    <connection from="-135" to="127" fromLane="0" toLane="0" via=":38_4_0" dir="s" state="m"/>
    <connection from="-135" to="131" fromLane="0" toLane="0" via=":38_5_0" dir="l" state="m"/>
    <connection from="-137" to="141" fromLane="0" toLane="0" via=":50_6_0" dir="r" state="M"/>
    <connection from="-137" to="139" fromLane="0" toLane="0" via=":50_7_0" dir="s" state="M"/>
    <connection from="-137" to="-51" fromLane="0" toLane="0" via=":50_8_0" dir="l" state="m"/>
    <connection from="-139" to="-51" fromLane="0" toLane="0" via=":50_0_0" dir="r" state="M"/>
    <connection from="-139" to="137" fromLane="0" toLane="0" via=":50_1_0" dir="s" state="M"/>
    <connection from="-139" to="141" fromLane="0" toLane="0" via=":50_2_0" dir="l" state="m"/>
    <connection from="-141" to="139" fromLane="0" toLane="0" via=":50_3_0" dir="r" state="m"/>
    <connection from="-141" to="-51" fromLane="0" toLane="0" via=":50_4_0" dir="s" state="m"/>
    <connection from="-141" to="137" fromLane="0" toLane="0" via=":50_5_0" dir="l" state="m"/>
    <connection from="-142" to="154" fromLane="0" toLane="0" via=":62_0_0" dir="r" state="m"/>
    <connection from="-142" to="-104" fromLane="0" toLane="0" via=":62_1_0" dir="s" state="m"/>
    <connection from="-142" to="-63" fromLane="0" toLane="0" via=":62_2_0" dir="l" state="m"/>
    <connection from="-154" to="-104" fromLane="0" toLane="0" via=":62_9_0" dir="r" state="M"/>
    <connection from="-154" to="-63" fromLane="0" toLane="0" via=":62_10_0" dir="s" state="M"/>
    <connection from="-154" to="142" fromLane="0" toLane="0" via=":62_11_0" dir="l" state="m"/>
    <connection from="-19" to="7" fromLane="0" toLane="0" via=":1_6_0" dir="r" state="m"/>
    <connection from="-19" to="3" fromLane="0" toLane="0" via=":1_7_0" dir="R" state="m"/>
    <connection from="-19" to="5" fromLane="0" toLane="0" via=":1_8_0" dir="l" state="m"/>
    <connection from="-22" to="-5" fromLane="0" toLane="0" via=":4_4_0" dir="r" state="M"/>
    <connection from="-22" to="28" fromLane="0" toLane="0" via=":4_5_0" dir="s" state="M"/>
    <connection from="-257" to="258" fromLane="0" toLane="0" via=":84_0_0" dir="L" state="M"/>
    <connection from="-257" to="-85" fromLane="0" toLane="0" via=":84_1_0" dir="l" state="m"/>
    <connection from="-258" to="-85" fromLane="0" toLane="0" via=":84_4_0" dir="r" state="M"/>
    <connection from="-258" to="257" fromLane="0" toLane="0" via=":84_5_0" dir="R" state="M"/>
    <connection from="-259" to="-257" fromLane="0" toLane="0" via=":102_0_0" dir="s" state="M"/>
    <connection from="-259" to="-103" fromLane="0" toLane="0" via=":102_1_0" dir="l" state="m"/>
    <connection from="-261" to="-259" fromLane="0" toLane="0" via=":109_0_0" dir="s" state="M"/>
    <connection from="-261" to="-110" fromLane="0" toLane="0" via=":109_1_0" dir="l" state="m"/>
    <connection from="-269" to="-118" fromLane="0" toLane="0" via=":117_0_0" dir="l" state="M"/>
    <connection from="-28" to="22" fromLane="0" toLane="0" via=":4_0_0" dir="s" state="M"/>
    <connection from="-28" to="-5" fromLane="0" toLane="0" via=":4_1_0" dir="l" state="m"/>
    <connection from="-29" to="31" fromLane="0" toLane="0" via=":6_2_0" dir="r" state="m"/>
    <connection from="-29" to="-7" fromLane="0" toLane="0" via=":6_3_0" dir="l" state="m"/>
    <connection from="-3" to="5" fromLane="0" toLane="0" via=":1_0_0" dir="s" state="m"/>
    <connection from="-3" to="19" fromLane="0" toLane="0" via=":1_1_0" dir="L" state="m"/>
    <connection from="-3" to="7" fromLane="0" toLane="0" via=":1_2_0" dir="l" state="m"/>
    <connection from="-31" to="-7" fromLane="0" toLane="0" via=":6_0_0" dir="s" state="M"/>
    <connection from="-31" to="29" fromLane="0" toLane="0" via=":6_1_0" dir="l" state="m"/>
    <connection from="-39" to="-29" fromLane="0" toLane="0" via=":18_3_0" dir="s" state="M"/>
    <connection from="-39" to="-19" fromLane="0" toLane="0" via=":18_4_0" dir="L" state="m"/>
    <connection from="-39" to="45" fromLane="0" toLane="0" via=":18_5_0" dir="l" state="m"/>
    <connection from="-45" to="39" fromLane="0" toLane="0" via=":18_6_0" dir="r" state="m"/>
    <connection from="-45" to="-29" fromLane="0" toLane="0" via=":18_7_0" dir="L" state="m"/>
    <connection from="-45" to="-19" fromLane="0" toLane="0" via=":18_8_0" dir="l" state="m"/>
    <connection from="-5" to="19" fromLane="0" toLane="0" via=":1_9_0" dir="r" state="M"/>
    <connection from="-5" to="7" fromLane="0" toLane="0" via=":1_10_0" dir="s" state="M"/>
    <connection from="-5" to="3" fromLane="0" toLane="0" via=":1_11_0" dir="L" state="m"/>
    <connection from="-51" to="63" fromLane="0" toLane="0" via=":2_0_0" dir="r" state="M"/>
    <connection from="-51" to="-3" fromLane="0" toLane="0" via=":2_1_0" dir="s" state="M"/>
    <connection from="-63" to="-3" fromLane="0" toLane="0" via=":2_4_0" dir="r" state="m"/>
    <connection from="-63" to="51" fromLane="0" toLane="0" via=":2_5_0" dir="l" state="m"/>
    <connection from="-65" to="-22" fromLane="0" toLane="0" via=":21_3_0" dir="s" state="M"/>
    <connection from="-65" to="103" fromLane="0" toLane="0" via=":21_4_0" dir="L" state="m"/>
    <connection from="-65" to="85" fromLane="0" toLane="0" via=":21_5_0" dir="l" state="m"/>
    <connection from="-7" to="3" fromLane="0" toLane="0" via=":1_3_0" dir="r" state="M"/>
    <connection from="-7" to="5" fromLane="0" toLane="0" via=":1_4_0" dir="s" state="M"/>
    <connection from="-7" to="19" fromLane="0" toLane="0" via=":1_5_0" dir="l" state="m"/>
    <connection from="-85" to="65" fromLane="0" toLane="0" via=":21_6_0" dir="r" state="m"/>
    <connection from="-85" to="-22" fromLane="0" toLane="0" via=":21_7_0" dir="L" state="m"/>
    <connection from="-85" to="103" fromLane="0" toLane="0" via=":21_8_0" dir="l" state="m"/>
    <connection from="103" to="259" fromLane="0" toLane="0" via=":102_2_0" dir="r" state="m"/>
    <connection from="103" to="-257" fromLane="0" toLane="0" via=":102_3_0" dir="l" state="m"/>
    <connection from="104" to="-63" fromLane="0" toLane="0" via=":62_6_0" dir="r" state="m"/>
    <connection from="104" to="142" fromLane="0" toLane="0" via=":62_7_0" dir="s" state="m"/>
    <connection from="104" to="154" fromLane="0" toLane="0" via=":62_8_0" dir="l" state="m"/>
    <connection from="110" to="261" fromLane="0" toLane="0" via=":109_2_0" dir="r" state="m"/>
    <connection from="110" to="-259" fromLane="0" toLane="0" via=":109_3_0" dir="l" state="m"/>
    <connection from="118" to="269" fromLane="0" toLane="0" via=":117_1_0" dir="r" state="M"/>
    <connection from="126" to="-137" fromLane="0" toLane="0" via=":125_0_0" dir="s" state="M"/>
    <connection from="127" to="-65" fromLane="0" toLane="0" via=":64_2_0" dir="r" state="M"/>
    <connection from="127" to="-258" fromLane="0" toLane="0" via=":64_3_0" dir="s" state="M"/>
    <connection from="137" to="-126" fromLane="0" toLane="0" via=":125_1_0" dir="s" state="M"/>
    <connection from="139" to="-142" fromLane="0" toLane="0" via=":138_0_0" dir="l" state="M"/>
    <connection from="142" to="-139" fromLane="0" toLane="0" via=":138_1_0" dir="r" state="M"/>
    <connection from="19" to="45" fromLane="0" toLane="0" via=":18_9_0" dir="r" state="m"/>
    <connection from="19" to="39" fromLane="0" toLane="0" via=":18_10_0" dir="R" state="m"/>
    <connection from="19" to="-29" fromLane="0" toLane="0" via=":18_11_0" dir="l" state="m"/>
    <connection from="22" to="103" fromLane="0" toLane="0" via=":21_0_0" dir="r" state="M"/>
    <connection from="22" to="85" fromLane="0" toLane="0" via=":21_1_0" dir="R" state="M"/>
    <connection from="22" to="65" fromLane="0" toLane="0" via=":21_2_0" dir="s" state="M"/>
    <connection from="257" to="-103" fromLane="0" toLane="0" via=":102_4_0" dir="r" state="M"/>
    <connection from="257" to="259" fromLane="0" toLane="0" via=":102_5_0" dir="s" state="M"/>
    <connection from="258" to="-127" fromLane="0" toLane="0" via=":64_4_0" dir="s" state="M"/>
    <connection from="258" to="-65" fromLane="0" toLane="0" via=":64_5_0" dir="l" state="m"/>
    <connection from="259" to="-110" fromLane="0" toLane="0" via=":109_4_0" dir="r" state="M"/>
    <connection from="259" to="261" fromLane="0" toLane="0" via=":109_5_0" dir="s" state="M"/>
    <connection from="28" to="104" fromLane="0" toLane="0" via=":27_2_0" dir="r" state="m"/>
    <connection from="28" to="110" fromLane="0" toLane="0" via=":27_3_0" dir="l" state="m"/>
    <connection from="29" to="-19" fromLane="0" toLane="0" via=":18_0_0" dir="r" state="M"/>
    <connection from="29" to="45" fromLane="0" toLane="0" via=":18_1_0" dir="R" state="M"/>
    <connection from="29" to="39" fromLane="0" toLane="0" via=":18_2_0" dir="s" state="M"/>
    <connection from="3" to="51" fromLane="0" toLane="0" via=":2_2_0" dir="s" state="M"/>
    <connection from="3" to="63" fromLane="0" toLane="0" via=":2_3_0" dir="l" state="m"/>
    <connection from="31" to="118" fromLane="0" toLane="0" via=":30_4_0" dir="s" state="M"/>
    <connection from="31" to="126" fromLane="0" toLane="0" via=":30_5_0" dir="l" state="m"/>
    <connection from="39" to="127" fromLane="0" toLane="0" via=":38_0_0" dir="r" state="M"/>
    <connection from="39" to="131" fromLane="0" toLane="0" via=":38_1_0" dir="s" state="M"/>
    <connection from="39" to="135" fromLane="0" toLane="0" via=":38_2_0" dir="l" state="m"/>
    <connection from="5" to="28" fromLane="0" toLane="0" via=":4_2_0" dir="r" state="m"/>
    <connection from="5" to="22" fromLane="0" toLane="0" via=":4_3_0" dir="l" state="m"/>
    <connection from="51" to="137" fromLane="0" toLane="0" via=":50_9_0" dir="r" state="m"/>
    <connection from="51" to="141" fromLane="0" toLane="0" via=":50_10_0" dir="s" state="m"/>
    <connection from="51" to="139" fromLane="0" toLane="0" via=":50_11_0" dir="l" state="m"/>
    <connection from="63" to="142" fromLane="0" toLane="0" via=":62_3_0" dir="r" state="M"/>
    <connection from="63" to="154" fromLane="0" toLane="0" via=":62_4_0" dir="s" state="M"/>
    <connection from="63" to="-104" fromLane="0" toLane="0" via=":62_5_0" dir="l" state="m"/>
    <connection from="65" to="-258" fromLane="0" toLane="0" via=":64_0_0" dir="r" state="m"/>
    <connection from="65" to="-127" fromLane="0" toLane="0" via=":64_1_0" dir="l" state="m"/>
    <connection from="7" to="29" fromLane="0" toLane="0" via=":6_4_0" dir="r" state="M"/>
    <connection from="7" to="31" fromLane="0" toLane="0" via=":6_5_0" dir="s" state="M"/>
    <connection from="85" to="257" fromLane="0" toLane="0" via=":84_2_0" dir="r" state="m"/>
    <connection from="85" to="258" fromLane="0" toLane="0" via=":84_3_0" dir="l" state="m"/>

    <connection from=":1_0" to="5" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":1_1" to="19" fromLane="0" toLane="0" dir="L" state="M"/>
    <connection from=":1_2" to="7" fromLane="0" toLane="0" dir="l" state="M"/>
    <connection from=":1_3" to="3" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":1_4" to="5" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":1_5" to="19" fromLane="0" toLane="0" via=":1_12_0" dir="l" state="m"/>
    <connection from=":1_12" to="19" fromLane="0" toLane="0" dir="l" state="M"/>
    <connection from=":1_6" to="7" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":1_7" to="3" fromLane="0" toLane="0" dir="R" state="M"/>
    <connection from=":1_8" to="5" fromLane="0" toLane="0" dir="l" state="M"/>
    <connection from=":1_9" to="19" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":1_10" to="7" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":1_11" to="3" fromLane="0" toLane="0" via=":1_13_0" dir="L" state="m"/>
    <connection from=":1_13" to="3" fromLane="0" toLane="0" dir="L" state="M"/>
    <connection from=":102_0" to="-257" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":102_1" to="-103" fromLane="0" toLane="0" via=":102_6_0" dir="l" state="m"/>
    <connection from=":102_6" to="-103" fromLane="0" toLane="0" dir="l" state="M"/>
    <connection from=":102_2" to="259" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":102_3" to="-257" fromLane="0" toLane="0" dir="l" state="M"/>
    <connection from=":102_4" to="-103" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":102_5" to="259" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":109_0" to="-259" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":109_1" to="-110" fromLane="0" toLane="0" via=":109_6_0" dir="l" state="m"/>
    <connection from=":109_6" to="-110" fromLane="0" toLane="0" dir="l" state="M"/>
    <connection from=":109_2" to="261" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":109_3" to="-259" fromLane="0" toLane="0" dir="l" state="M"/>
    <connection from=":109_4" to="-110" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":109_5" to="261" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":117_0" to="-118" fromLane="0" toLane="0" dir="l" state="M"/>
    <connection from=":117_1" to="269" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":125_0" to="-137" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":125_1" to="-126" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":138_0" to="-142" fromLane="0" toLane="0" dir="l" state="M"/>
    <connection from=":138_1" to="-139" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":18_0" to="-19" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":18_1" to="45" fromLane="0" toLane="0" dir="R" state="M"/>
    <connection from=":18_2" to="39" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":18_3" to="-29" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":18_4" to="-19" fromLane="0" toLane="0" via=":18_12_0" dir="L" state="m"/>
    <connection from=":18_12" to="-19" fromLane="0" toLane="0" dir="L" state="M"/>
    <connection from=":18_5" to="45" fromLane="0" toLane="0" via=":18_13_0" dir="l" state="m"/>
    <connection from=":18_13" to="45" fromLane="0" toLane="0" dir="l" state="M"/>
    <connection from=":18_6" to="39" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":18_7" to="-29" fromLane="0" toLane="0" dir="L" state="M"/>
    <connection from=":18_8" to="-19" fromLane="0" toLane="0" dir="l" state="M"/>
    <connection from=":18_9" to="45" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":18_10" to="39" fromLane="0" toLane="0" dir="R" state="M"/>
    <connection from=":18_11" to="-29" fromLane="0" toLane="0" dir="l" state="M"/>
    <connection from=":2_0" to="63" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":2_1" to="-3" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":2_2" to="51" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":2_3" to="63" fromLane="0" toLane="0" via=":2_6_0" dir="l" state="m"/>
    <connection from=":2_6" to="63" fromLane="0" toLane="0" dir="l" state="M"/>
    <connection from=":2_4" to="-3" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":2_5" to="51" fromLane="0" toLane="0" dir="l" state="M"/>
    <connection from=":21_0" to="103" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":21_1" to="85" fromLane="0" toLane="0" dir="R" state="M"/>
    <connection from=":21_2" to="65" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":21_3" to="-22" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":21_4" to="103" fromLane="0" toLane="0" via=":21_12_0" dir="L" state="m"/>
    <connection from=":21_12" to="103" fromLane="0" toLane="0" dir="L" state="M"/>
    <connection from=":21_5" to="85" fromLane="0" toLane="0" via=":21_13_0" dir="l" state="m"/>
    <connection from=":21_13" to="85" fromLane="0" toLane="0" dir="l" state="M"/>
    <connection from=":21_6" to="65" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":21_7" to="-22" fromLane="0" toLane="0" dir="L" state="M"/>
    <connection from=":21_8" to="103" fromLane="0" toLane="0" dir="l" state="M"/>
    <connection from=":21_9" to="85" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":21_10" to="65" fromLane="0" toLane="0" dir="R" state="M"/>
    <connection from=":21_11" to="-22" fromLane="0" toLane="0" dir="l" state="M"/>
    <connection from=":27_0" to="110" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":27_1" to="-28" fromLane="0" toLane="0" via=":27_6_0" dir="l" state="m"/>
    <connection from=":27_6" to="-28" fromLane="0" toLane="0" dir="l" state="M"/>
    <connection from=":27_2" to="104" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":27_3" to="110" fromLane="0" toLane="0" dir="l" state="M"/>
    <connection from=":27_4" to="-28" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":27_5" to="104" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":30_0" to="-31" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":30_1" to="118" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":30_2" to="126" fromLane="0" toLane="0" dir="R" state="M"/>
    <connection from=":30_3" to="-31" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":30_4" to="118" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":30_5" to="126" fromLane="0" toLane="0" via=":30_6_0" dir="l" state="m"/>
    <connection from=":30_6" to="126" fromLane="0" toLane="0" dir="l" state="M"/>
    <connection from=":38_0" to="127" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":38_1" to="131" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":38_2" to="135" fromLane="0" toLane="0" via=":38_12_0" dir="l" state="m"/>
    <connection from=":38_12" to="135" fromLane="0" toLane="0" dir="l" state="M"/>
    <connection from=":38_3" to="-39" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":38_4" to="127" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":38_5" to="131" fromLane="0" toLane="0" dir="l" state="M"/>
    <connection from=":38_6" to="135" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":38_7" to="-39" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":38_8" to="127" fromLane="0" toLane="0" via=":38_13_0" dir="l" state="m"/>
    <connection from=":38_13" to="127" fromLane="0" toLane="0" dir="l" state="M"/>
    <connection from=":38_9" to="131" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":38_10" to="135" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":38_11" to="-39" fromLane="0" toLane="0" dir="l" state="M"/>
    <connection from=":4_0" to="22" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":4_1" to="-5" fromLane="0" toLane="0" via=":4_6_0" dir="l" state="m"/>
    <connection from=":4_6" to="-5" fromLane="0" toLane="0" dir="l" state="M"/>
    <connection from=":4_2" to="28" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":4_3" to="22" fromLane="0" toLane="0" dir="l" state="M"/>
    <connection from=":4_4" to="-5" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":4_5" to="28" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":50_0" to="-51" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":50_1" to="137" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":50_2" to="141" fromLane="0" toLane="0" via=":50_12_0" dir="l" state="m"/>
    <connection from=":50_12" to="141" fromLane="0" toLane="0" dir="l" state="M"/>
    <connection from=":50_3" to="139" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":50_4" to="-51" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":50_5" to="137" fromLane="0" toLane="0" dir="l" state="M"/>
    <connection from=":50_6" to="141" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":50_7" to="139" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":50_8" to="-51" fromLane="0" toLane="0" via=":50_13_0" dir="l" state="m"/>
    <connection from=":50_13" to="-51" fromLane="0" toLane="0" dir="l" state="M"/>
    <connection from=":50_9" to="137" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":50_10" to="141" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":50_11" to="139" fromLane="0" toLane="0" dir="l" state="M"/>
    <connection from=":6_0" to="-7" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":6_1" to="29" fromLane="0" toLane="0" via=":6_6_0" dir="l" state="m"/>
    <connection from=":6_6" to="29" fromLane="0" toLane="0" dir="l" state="M"/>
    <connection from=":6_2" to="31" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":6_3" to="-7" fromLane="0" toLane="0" dir="l" state="M"/>
    <connection from=":6_4" to="29" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":6_5" to="31" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":62_0" to="154" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":62_1" to="-104" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":62_2" to="-63" fromLane="0" toLane="0" dir="l" state="M"/>
    <connection from=":62_3" to="142" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":62_4" to="154" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":62_5" to="-104" fromLane="0" toLane="0" via=":62_12_0" dir="l" state="m"/>
    <connection from=":62_12" to="-104" fromLane="0" toLane="0" dir="l" state="M"/>
    <connection from=":62_6" to="-63" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":62_7" to="142" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":62_8" to="154" fromLane="0" toLane="0" dir="l" state="M"/>
    <connection from=":62_9" to="-104" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":62_10" to="-63" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":62_11" to="142" fromLane="0" toLane="0" via=":62_13_0" dir="l" state="m"/>
    <connection from=":62_13" to="142" fromLane="0" toLane="0" dir="l" state="M"/>
    <connection from=":64_0" to="-258" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":64_1" to="-127" fromLane="0" toLane="0" dir="l" state="M"/>
    <connection from=":64_2" to="-65" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":64_3" to="-258" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":64_4" to="-127" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":64_5" to="-65" fromLane="0" toLane="0" via=":64_6_0" dir="l" state="m"/>
    <connection from=":64_6" to="-65" fromLane="0" toLane="0" dir="l" state="M"/>
    <connection from=":84_0" to="258" fromLane="0" toLane="0" dir="L" state="M"/>
    <connection from=":84_1" to="-85" fromLane="0" toLane="0" via=":84_6_0" dir="l" state="m"/>
    <connection from=":84_6" to="-85" fromLane="0" toLane="0" dir="l" state="M"/>
    <connection from=":84_2" to="257" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":84_3" to="258" fromLane="0" toLane="0" dir="l" state="M"/>
    <connection from=":84_4" to="-85" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":84_5" to="257" fromLane="0" toLane="0" dir="R" state="M"/>

</net>
